"""The Blender side: the only package that imports bpy (operators, panels, scene I/O)."""
from . import live, operators, panels, properties, render_engine

_cli_handle = None


def register():
    global _cli_handle
    properties.register()
    operators.register()
    panels.register()
    render_engine.register()
    live.register()
    import bpy

    from . import cli
    _cli_handle = bpy.utils.register_cli_command("radiosity", cli.command)


def unregister():
    global _cli_handle
    import bpy
    if _cli_handle is not None:
        bpy.utils.unregister_cli_command(_cli_handle)
        _cli_handle = None
    live.unregister()
    render_engine.unregister()
    panels.unregister()
    operators.unregister()
    properties.unregister()
