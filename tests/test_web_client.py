"""The exports in a real web client: three.js in headless Chromium with the example module
(examples/three/radiosity_baker.js) and the example page (examples/three/index.html). A
normal-mapped wall lit from one side, baked with directional lightmaps (L1 and dominant
direction): its bumps that face the lamp are brighter, as the lamp's direction says, and
with a flat normal it is the plain lightmap. Probes: a white sphere lit by three's
LightProbe from the exported probes shows what our own evaluation of them says."""
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
bpy = pytest.importorskip("bpy")
sys.path[:0] = [os.path.join(ROOT, "addon"), os.path.join(ROOT, "tests", "web")]
import standalone  # noqa: E402

from core.formats import images  # noqa: E402
from core.formats.probes import TO_GLTF  # noqa: E402
from core.probes import sh  # noqa: E402
from core.probes.lookup import probe_irradiance  # noqa: E402
from tests.support.blends import cornell_blend  # noqa: E402

standalone.load_extension()
scene_probes = sys.modules[standalone.MODULE + ".addon.probes"]
pytestmark = [pytest.mark.browser, pytest.mark.skipif(bpy.app.version < (5, 0, 0), reason="one browser run is enough")]

LAMP = np.array([-1.2, -1.5, 0.0])
TILT = np.radians(20.0)
STRIPES = 8
SIZE = 256
VIEW = 2.2  # the orthographic camera's width, over the 2 m wall



def _normal_mapped_wall():
    """A 2 x 2 m wall in the plane y = 0 facing -y, its normal map vertical stripes tilted by
    -+TILT about the vertical (even stripes towards -x, where the lamp is), a point lamp in
    front and to the left, an orthographic camera square on."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    mesh = bpy.data.meshes.new("Wall")
    mesh.from_pydata([(-1, 0, -1), (1, 0, -1), (1, 0, 1), (-1, 0, 1)], [], [(0, 1, 2, 3)])
    mesh.uv_layers.new(name="UVMap").uv.foreach_set("vector", [0, 0, 1, 0, 1, 1, 0, 1])
    wall = bpy.data.objects.new("Wall", mesh)
    scene.collection.objects.link(wall)
    u = (np.arange(64) + 0.5) / 64
    sign = np.where((u * STRIPES).astype(int) % 2 == 0, -1.0, 1.0)
    n = np.stack([sign * np.sin(TILT), np.zeros(64), np.full(64, np.cos(TILT))], 1)
    px = np.ones((64, 64, 4), np.float32)
    px[..., :3] = 0.5 + 0.5 * n[None]
    bumps = bpy.data.images.new("Bumps", 64, 64)
    bumps.colorspace_settings.name = "Non-Color"
    bumps.pixels.foreach_set(px.reshape(-1))
    bumps.pack()
    mat = bpy.data.materials.new("Wall")
    mat.use_nodes = True
    nt = mat.node_tree
    bsdf = next(node for node in nt.nodes if node.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Base Color"].default_value = (0.8, 0.8, 0.8, 1.0)
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = bumps
    nmap = nt.nodes.new("ShaderNodeNormalMap")
    nmap.uv_map = "UVMap"
    nt.links.new(tex.outputs["Color"], nmap.inputs["Color"])
    nt.links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    mesh.materials.append(mat)
    lamp = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    lamp.data.energy, lamp.data.shadow_soft_size = 60.0, 0.0
    lamp.location = LAMP
    scene.collection.objects.link(lamp)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.type, cam.data.ortho_scale = "ORTHO", VIEW
    cam.location, cam.rotation_euler = (0.0, -3.0, 0.0), (np.pi / 2, 0.0, 0.0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    s = scene.radiosity
    s.quality, s.target, s.lightmap_content = "draft", "LIGHTMAP", "LIGHT"
    s.lightmap_size, s.lightmap_resolution = "RESOLUTION", 128
    return scene


def _shot(folder, tmp_path, name, **query):
    from render_glb import render, srgb_to_linear
    png = tmp_path / f"{name}.png"
    info = render(str(folder / "scene.glb"), str(png), SIZE, SIZE, query={"mode": "original", "pi": "0", **query})
    return srgb_to_linear(images.read_png(str(png))[..., :3].astype(np.float64)).mean(-1), info


def _stripes():
    """Per pixel (row 0 at the bottom): the wall point's x, z, which stripe's sign, and the
    pixels well inside a stripe and the wall."""
    c = ((np.arange(SIZE) + 0.5) / SIZE - 0.5) * VIEW
    x, z = np.meshgrid(c, c)
    u = (x + 1) / 2
    k = np.floor(u * STRIPES)
    inside = (np.abs(x) < 0.95) & (np.abs(z) < 0.95) & (np.abs(u * STRIPES - k - 0.5) < 0.25)
    return x, z, np.where(k % 2 == 0, -1.0, 1.0), inside


@pytest.mark.parametrize("encoding", ["SH", "DOMINANT"])
def test_a_normal_mapped_wall_turns_its_directional_lightmap_with_the_bumps(tmp_path, encoding):
    scene = _normal_mapped_wall()
    scene.radiosity.directional = encoding
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    folder = tmp_path / "set"
    assert bpy.ops.radiosity.export_lightmaps(directory=str(folder)) == {"FINISHED"}
    plain, info = _shot(folder, tmp_path, "plain", l1="0", normals="flat")
    assert info["lightmaps"] and info["lightmaps"][0]["directional"] is None
    flat, info = _shot(folder, tmp_path, "flat", normals="flat")
    assert info["lightmaps"][0]["directional"] == ("l1" if encoding == "SH" else "dominant")
    bumped, _ = _shot(folder, tmp_path, "bumped")
    x, z, sign, inside = _stripes()
    lit = inside & (plain > 0.05)
    assert lit.sum() > 5000 and plain.max() < 0.9 and bumped.max() < 0.99  # unclipped
    # a flat normal: the plain lightmap
    np.testing.assert_allclose(flat[lit], plain[lit], rtol=0.02)
    # the bumps: each pixel's factor from the lamp's direction there (the wall has only direct light)
    p = np.stack([x, np.zeros_like(x), z], -1)
    w = LAMP - p
    w /= np.linalg.norm(w, axis=-1, keepdims=True)
    n = np.array([0.0, -1.0, 0.0])
    r = w - (w @ n)[..., None] * n
    r /= (w @ n)[..., None]  # L1 / L0: the slope towards the lamp
    n2 = sign[..., None] * np.sin(TILT) * np.array([1.0, 0.0, 0.0]) + np.cos(TILT) * n
    if encoding == "SH":
        factor = np.cos(TILT) + np.einsum("...a,...a->...", r, n2)
    else:
        s = np.einsum("...a,...a->...", r, r)[..., None]
        d = (1 - s) / (2 * (1 + s)) * n + r / (1 + s)
        factor = (np.einsum("...a,...a->...", n2, d) + 0.5) * (1 + s[..., 0])
    facing, away = lit & (sign < 0), lit & (sign > 0)
    assert np.all(factor[facing] > 1) and np.median(bumped[facing] / plain[facing]) > 1.1
    assert np.median(bumped[away] / plain[away]) < 0.9  # brighter where the bumps face the lamp
    np.testing.assert_allclose(np.median(bumped[facing] / plain[facing]), np.median(factor[facing]), rtol=0.03)
    np.testing.assert_allclose(np.median(bumped[away] / plain[away]), np.median(factor[away]), rtol=0.03)
    print(f"{encoding}: flat/plain {np.abs(flat[lit] / plain[lit] - 1).max():.4f}; bumped/(plain x factor) "
          f"median {np.median(np.abs(bumped[lit] / (plain[lit] * factor[lit]) - 1)):.4f} "
          f"max {np.abs(bumped[lit] / (plain[lit] * factor[lit]) - 1).max():.4f}")
    np.testing.assert_allclose(bumped[lit], plain[lit] * factor[lit], rtol=0.05)


def test_a_sphere_lit_by_three_js_light_probes_shows_our_probes(tmp_path):
    from render_glb import render, srgb_to_linear
    cornell_blend(tmp_path)
    scene = bpy.context.scene
    s = scene.radiosity
    s.quality, s.probes = "draft", "GRID"
    s.probe_min, s.probe_max, s.probe_resolution = (0.1, 0.1, 0.1), (0.45, 0.45, 0.45), (3, 3, 3)
    s.target, s.lightmap_size, s.lightmap_resolution = "LIGHTMAP", "RESOLUTION", 64
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    x, c, inside, _ = scene_probes.stored(scene)
    folder = tmp_path / "set"
    assert bpy.ops.radiosity.export_lightmaps(directory=str(folder)) == {"FINISHED"}
    at = np.array([0.21, 0.33, 0.25])  # between probes: the blend of the nearest four
    at_gltf = at @ TO_GLTF.T
    exposure, albedo, radius = 6.0, 0.8, 0.02
    png = tmp_path / "sphere.png"
    info = render(str(folder / "scene.glb"), str(png), 128, 128,
                  query={"mode": "probe", "at": ",".join(f"{v:.6f}" for v in at_gltf), "exposure": str(exposure),
                         "albedo": str(albedo), "r": str(radius)})
    assert info["count"] == 27
    shown = srgb_to_linear(images.read_png(str(png))[..., :3].astype(np.float64))
    # the sphere's normal at each pixel (orthographic, looking down glTF's -z), back in Blender's axes
    cc = ((np.arange(128) + 0.5) / 128 - 0.5) * 2
    gx, gy = np.meshgrid(cc, cc)
    on = gx ** 2 + gy ** 2 < 0.9 ** 2
    ng = np.stack([gx[on], gy[on], np.sqrt(1 - gx[on] ** 2 - gy[on] ** 2)], 1)
    nb = ng @ TO_GLTF  # TO_GLTF is orthogonal: its transpose takes glTF's axes back to ours
    ours = albedo * exposure * probe_irradiance(x, c, inside, np.repeat(at[None], len(nb), 0), nb) / np.pi
    assert ours.max() < 1.0 and ours.mean() > 0.1  # on the 8-bit scale, unclipped
    print(f"probe sphere: max |three - ours| {np.abs(shown[on] - ours).max():.4f} of peak {ours.max():.3f}")
    np.testing.assert_allclose(shown[on], ours, atol=0.01 * ours.max() + 0.004, rtol=0.02)
    # and three's blended coefficients are ours, turned into glTF's frame
    blended = np.array(info["sh"])
    d2 = ((x - at) ** 2).sum(1)
    near = np.argsort(d2)[:4]
    wts = 1 / d2[near]
    np.testing.assert_allclose(blended, sh.rotation(TO_GLTF) @ (wts @ c[near].reshape(4, -1) / wts.sum()).reshape(9, 3),
                               rtol=1e-4, atol=1e-6)
    # the example page loads the same set: lightmaps on, a ball lit by the probes where it is
    page = render(str(folder / "scene.glb"), str(tmp_path / "page.png"), 320, 240, query={"dir": "/glb/"},
                  page="/examples/three/index.html")
    assert page["probes"] == 27 and page["lightmaps"] and min(page["probeLight"]) > 0
