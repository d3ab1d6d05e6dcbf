"""Sample .blend files made by the Blender under test (4.x cannot read 5.0's files)."""
import os


def cornell_blend(tmp_path):
    """The Cornell box written into tmp_path and opened; its path."""
    import bpy

    from sample_blends import make_samples
    path = os.path.join(str(tmp_path), "cornell_box.blend")
    make_samples.cornell(path)
    bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    return path
