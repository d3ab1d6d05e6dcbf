"""The Blender side: the only package that imports bpy (operators, panels, scene I/O)."""


def register():
    pass


def unregister():
    pass
