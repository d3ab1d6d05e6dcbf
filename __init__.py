"""Radiosity Baker: the extension's entry point. Everything that touches bpy is in addon/."""


def register():
    from .addon import register as _register
    _register()


def unregister():
    from .addon import unregister as _unregister
    _unregister()
