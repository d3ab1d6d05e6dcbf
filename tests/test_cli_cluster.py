"""`radiosity bake --cluster` in the real bpy module: the extension's own copy of the core on
the caller, the installed names on a local cluster's 2 worker processes; the sample scenes'
colour attributes and a lightmap equal to the local bake's, and the refusals."""
import json
import os
import sys

import numpy as np
import pytest

pytest.importorskip("distributed")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
bpy = pytest.importorskip("bpy")
sys.path.insert(0, os.path.join(ROOT, "addon"))
import standalone  # noqa: E402

from tests.support.agreement import loop_colours  # noqa: E402

standalone.load_extension()
cli = sys.modules[standalone.MODULE + ".addon.cli"]
pytestmark = [pytest.mark.slow, pytest.mark.skipif(bpy.app.version < (5, 0, 0), reason="the cluster runs on 5.0")]
SAMPLES = os.path.join(ROOT, "sample_blends")


def _colours(path):
    bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    return {ob.name: loop_colours(ob) for ob in bpy.context.scene.objects if ob.type == "MESH"
            and ob.data.color_attributes.get("Radiosity") is not None}


def _lightmap(path):
    bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    image = bpy.data.images["Radiosity_lightmap"]
    px = np.empty(image.size[0] * image.size[1] * 4, np.float32)
    image.pixels.foreach_get(px)
    return px


@pytest.mark.parametrize("scene", ["cornell_box", "lamp_room"])
def test_a_cluster_bake_from_the_command_line_equals_the_local_one(tmp_path, capsys, scene):
    src = os.path.join(SAMPLES, f"{scene}.blend")
    local, remote = str(tmp_path / "local.blend"), str(tmp_path / "remote.blend")
    assert cli.command(["bake", src, "-o", local, "--quality", "draft"]) == 0
    assert cli.command(["bake", src, "-o", remote, "--quality", "draft", "--cluster", "local:2", "--json"]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines() if x.startswith("{")]
    assert lines[-1]["done"] and any(0 < x.get("progress", 0) < 1 for x in lines[:-1])
    a, b = _colours(local), _colours(remote)
    assert a.keys() == b.keys() and len(a) > 3
    for name in a:
        assert np.abs(a[name] - b[name]).max() <= 1e-6 * max(np.abs(a[name]).max(), 1e-12), name


def test_a_cluster_lightmap_equals_the_local_one(tmp_path):
    src = os.path.join(SAMPLES, "cornell_box.blend")
    local, remote = str(tmp_path / "local.blend"), str(tmp_path / "remote.blend")
    common = ["--quality", "draft", "--target", "lightmap", "--resolution", "64"]
    assert cli.command(["bake", src, "-o", local, *common]) == 0
    assert cli.command(["bake", src, "-o", remote, *common, "--cluster", "local:2"]) == 0
    a, b = _lightmap(local), _lightmap(remote)
    assert np.abs(a - b).max() <= 1e-6 * np.abs(a).max()


def test_cluster_refusals_write_nothing(tmp_path, capsys):
    src = os.path.join(SAMPLES, "cornell_box.blend")
    out = str(tmp_path / "out.blend")
    assert cli.command(["bake", src, "-o", out, "--cluster", "tcp://127.0.0.1:9", "--json"]) == 1
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().out
    assert cli.command(["bake", src, "-o", out, "--cluster", "local:2", "--cache", str(tmp_path), "--json"]) == 1
    assert "--cache keeps the form factors" in capsys.readouterr().out
    assert cli.command(["bake", src, "-o", out, "--cluster", "elsewhere", "--json"]) == 1
    assert "local:N or tcp://HOST:PORT" in capsys.readouterr().out
    assert not os.path.exists(out)
