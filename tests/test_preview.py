"""The Radiosity Preview render engine in the real bpy module: Blender's camera conventions,
F12 / render.render, the command line, the sample scenes against converged Cycles renders,
and mirror and glass checked against exact sphere optics."""
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
bpy = pytest.importorskip("bpy")
sys.path.insert(0, os.path.join(ROOT, "addon"))
import standalone  # noqa: E402

EXT = standalone.load_extension()
preview_scene = sys.modules[standalone.MODULE + ".addon.preview_scene"]
render_engine = sys.modules[standalone.MODULE + ".addon.render_engine"]
CORNELL = os.path.join(ROOT, "sample_blends", "cornell_box.blend")
SPHERES = os.path.join(ROOT, "sample_blends", "cornell_spheres.blend")
# the sample spheres (sample_blends/make_samples.py)
MIRROR, GLASS, RADIUS = np.array([0.40, -0.38, 0.1]), np.array([0.17, -0.17, 0.1]), 0.1


def open_blend(path):
    bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    return bpy.context.scene


def render(scene, width, height, samples=4, path=None, sharp=False):
    """Render through bpy.ops.render.render into an EXR and read it back: (h, w, 3), row 0 at the bottom."""
    import tempfile
    r = scene.render
    r.engine = "RADIOSITY_PREVIEW"
    r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
    scene.radiosity.preview_samples = samples
    scene.radiosity.preview_sharp_shadows = sharp
    r.image_settings.file_format = "OPEN_EXR"
    r.image_settings.color_depth = "32"
    path = path or os.path.join(tempfile.mkdtemp(prefix="preview-"), "out.exr")
    r.filepath = path
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    img = bpy.data.images.load(path)
    px = np.empty(width * height * 4, np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px.reshape(height, width, 4)[..., :3].astype(np.float64)


@pytest.mark.parametrize("cam", [
    dict(type="PERSP", sensor_fit="AUTO", size=(64, 40)),
    dict(type="PERSP", sensor_fit="AUTO", size=(40, 64), shift_x=0.2, shift_y=-0.1),
    dict(type="PERSP", sensor_fit="VERTICAL", size=(64, 40), lens=20.0),
    dict(type="PERSP", sensor_fit="HORIZONTAL", size=(50, 70), aspect=(1.0, 2.0)),
    dict(type="ORTHO", sensor_fit="AUTO", size=(64, 48), ortho_scale=1.3, shift_x=-0.15),
])
def test_camera_projects_as_blender_does(cam):
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector
    scene = open_blend(CORNELL)
    ob = scene.camera
    data = ob.data
    data.type, data.sensor_fit = cam["type"], cam["sensor_fit"]
    data.shift_x, data.shift_y = cam.get("shift_x", 0.0), cam.get("shift_y", 0.0)
    data.lens, data.ortho_scale = cam.get("lens", 35.0), cam.get("ortho_scale", 1.0)
    data.sensor_height = 18.0
    r = scene.render
    (r.resolution_x, r.resolution_y), r.resolution_percentage = cam["size"], 100
    r.pixel_aspect_x, r.pixel_aspect_y = cam.get("aspect", (1.0, 1.0))
    ob.rotation_euler = (1.5, 0.1, 3.0)
    bpy.context.view_layer.update()
    w, h = preview_scene.render_size(scene)
    ours = preview_scene.camera_of(scene, ob, w, h)
    pts = np.random.default_rng(0).uniform((0, -0.56, 0), (0.56, 0, 0.55), (40, 3))
    px, depth = ours.project(pts)
    theirs = np.array([world_to_camera_view(scene, ob, Vector(p))[:] for p in pts])
    assert np.allclose(px / [w, h], theirs[:, :2], atol=1e-6)
    # and the rays through those pixels pass through the points
    o, d, _, _ = ours.rays(px[:, 0], px[:, 1])
    t = np.einsum("ij,ij->i", pts - o, d)
    assert np.allclose(o + t[:, None] * d, pts, atol=1e-6)


def relative_error(ours, ref, mask):
    r = np.maximum(ref[mask].mean(-1), 1e-12)
    return np.abs(ours[mask].mean(-1) - ref[mask].mean(-1)) / r


def reference(name):
    ref = np.load(os.path.join(ROOT, "tests", "data", f"{name}_render.npz"))
    a, b = ref["image_a"].astype(np.float64), ref["image_b"].astype(np.float64)
    return 0.5 * (a + b), a, b, (int(ref["width"]), int(ref["height"]))


@pytest.mark.cycles
def test_diffuse_cornell_box_matches_cycles_and_is_noise_free():
    cyc, a, b, (w, h) = reference("cornell_box")
    scene = open_blend(CORNELL)
    lum = cyc.mean(-1)
    # the lamp (saturated) and the black background outside the box are left out
    mask = (lum > 0.02 * lum.mean()) & (lum < 5.0)
    noise = relative_error(a, b, mask) / 2  # the reference's own
    # sharp shadows: the direct light per pixel, the indirect from a bake at "high"
    scene.radiosity.quality = "high"
    scene.radiosity.preview_light_samples = 4  # x 64 anti-aliasing samples: 256 light samples a pixel
    sharp = render(scene, w, h, samples=64, sharp=True)
    err = relative_error(sharp, cyc, mask)
    print(f"sharp shadows: mean relative error {err.mean():.4f}, reference noise {noise.mean():.4f}")
    assert err.mean() <= 0.03
    # the colour attribute of a medium bake: its 8 x 8 grid of vertices per wall cannot hold
    # the shadows' shape, which is what sharp shadows are for
    scene.radiosity.quality = "medium"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    baked = render(scene, w, h, samples=16)
    err_baked = relative_error(baked, cyc, mask)
    print(f"baked attribute: mean relative error {err_baked.mean():.4f}")
    assert err_baked.mean() <= 0.06
    # a patch of the back wall with no edge or shadow in it: no pixel noise in either (its
    # light changes by some 15 % across the patch, so the spread is taken about that shape;
    # Cycles' 16384 samples a pixel leave more)
    cam = preview_scene.camera_of(scene, scene.camera, w, h)
    cx, cy = sphere_disk(cam, np.array([0.3, -0.559, 0.45]))
    rows, cols = slice(int(cy) - 4, int(cy) + 4), slice(int(cx) - 4, int(cx) + 4)
    print("noise over the patch: sharp %.5f, baked %.5f, Cycles %.5f" % tuple(
        noise_over(x[rows, cols].mean(-1)) for x in (sharp, baked, cyc)))
    for img in (sharp, baked):
        assert noise_over(img[rows, cols].mean(-1)) < 0.005


def noise_over(patch):
    """Relative standard deviation of a patch about the quadratic surface that fits it: the
    light's own smooth change across the patch is not noise."""
    ys, xs = np.mgrid[0:patch.shape[0], 0:patch.shape[1]]
    x, y = xs.reshape(-1), ys.reshape(-1)
    A = np.stack([np.ones(patch.size), x, y, x * x, x * y, y * y], 1)
    coef, *_ = np.linalg.lstsq(A, patch.reshape(-1), rcond=None)
    return float((patch.reshape(-1) - A @ coef).std() / patch.mean())


WALLS = (("green", 0, 0.0), ("red", 0, 0.5528), ("floor", 2, 0.0), ("ceiling", 2, 0.5488), ("back", 1, -0.5592))


def _sphere_t(o, d, c, r, far=False):
    oc = o - c
    b = np.einsum("ij,ij->i", d, oc)
    disc = b * b - (np.einsum("ij,ij->i", oc, oc) - r * r)
    t = -b + np.sqrt(np.maximum(disc, 0)) if far else -b - np.sqrt(np.maximum(disc, 0))
    return np.where(disc > 0, t, np.nan)


def _snell(d, n, eta):
    """Refraction of unit d through a surface with unit normal n facing d's origin side."""
    c = -np.einsum("ij,ij->i", d, n)
    k = 1 - eta * eta * (1 - c * c)
    t = eta * d + (eta * c - np.sqrt(np.maximum(k, 0)))[:, None] * n
    return t, k > 0


def _wall(p, d, others):
    """Which Cornell wall the rays (p, d) meet first, '' when it leaves by the open front
    or meets one of the spheres in `others` first; and how far the hit is from the wall's
    edges (m)."""
    best = np.full(len(p), np.inf)
    name = np.full(len(p), "", dtype=object)
    margin = np.zeros(len(p))
    lo, hi = np.array([0.0, -0.5592, 0.0]), np.array([0.5528, 0.0, 0.5488])
    for label, axis, plane in WALLS:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (plane - p[:, axis]) / d[:, axis]
        q = p + t[:, None] * d
        free = np.arange(3) == axis
        inside = np.all((q >= lo - 1e-9) | free, 1) & np.all((q <= hi + 1e-9) | free, 1)
        ok = (t > 1e-9) & inside & (t < best)
        best[ok], name[ok] = t[ok], label
        other = [k for k in range(3) if k != axis]
        m = np.min(np.concatenate([q[:, other] - lo[other], hi[other] - q[:, other]], 1), 1)
        margin[ok] = m[ok]
    for c in others:
        t = _sphere_t(p, d, c, RADIUS)
        name[(t > 1e-9) & (t < best)] = ""
    return name, margin


def optics_truth(cam, kind):
    """For every pixel centre that sees the mirror (kind 'mirror') or glass sphere: the wall
    its exact sphere's reflection (or two refractions, IOR 1.5) leads to, the same for four
    points around the centre (else ''), from the camera (checked against Blender above)."""
    c = MIRROR if kind == "mirror" else GLASS
    other = [GLASS] if kind == "mirror" else [MIRROR]
    ys, xs = np.mgrid[0:cam.height, 0:cam.width]
    labels = []
    for dx, dy in ((0, 0), (-0.35, -0.35), (0.35, -0.35), (-0.35, 0.35), (0.35, 0.35)):
        o, d, _, _ = cam.rays(xs.reshape(-1) + 0.5 + dx, ys.reshape(-1) + 0.5 + dy)
        t = _sphere_t(o, d, c, RADIUS)
        hit = np.isfinite(t) & (t > 0)
        # the other sphere in front of this one hides it
        t_other = _sphere_t(o, d, other[0], RADIUS)
        hit &= ~(np.isfinite(t_other) & (t_other > 0) & (t_other < t))
        p = o + np.nan_to_num(t)[:, None] * d
        n = (p - c) / RADIUS
        if kind == "mirror":
            out_p, out_d, ok = p, d - 2 * np.einsum("ij,ij->i", d, n)[:, None] * n, hit
            # grazing hits are too sensitive to the mesh's facets
            ok &= -np.einsum("ij,ij->i", d, n) > 0.3
        else:
            t1, ok1 = _snell(d, n, 1 / 1.5)
            ok = hit & ok1 & (-np.einsum("ij,ij->i", d, n) > 0.5)
            t2 = _sphere_t(p + 1e-9 * t1, t1, c, RADIUS, far=True)
            q = p + np.nan_to_num(t2)[:, None] * t1
            n2 = (q - c) / RADIUS
            out_d, ok2 = _snell(t1, -n2, 1.5)
            ok &= ok2 & (-np.einsum("ij,ij->i", t1, -n2) > 0.5)
            out_p = q
        name, margin = _wall(out_p, out_d / np.linalg.norm(out_d, axis=1, keepdims=True), other)
        name[~ok | (margin < 0.03)] = ""
        labels.append(name)
    stable = np.where(np.all([l == labels[0] for l in labels], 0), labels[0], "")
    return stable.reshape(cam.height, cam.width)


def sphere_disk(cam, c):
    px, _ = cam.project(c[None])
    return px[0]


@pytest.mark.slow
def test_mirror_and_glass_show_what_sphere_optics_predict():
    scene = open_blend(SPHERES)
    scene.radiosity.quality = "draft"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    w = h = 128
    img = render(scene, w, h, samples=4)
    cam = preview_scene.camera_of(scene, scene.camera, w, h)
    for kind, centre in (("mirror", MIRROR), ("glass", GLASS)):
        truth = optics_truth(cam, kind)
        red, green = truth == "red", truth == "green"
        assert red.sum() + green.sum() >= 15, (kind, red.sum(), green.sum())
        # the red and green walls, as the exact sphere predicts them, at each of those pixels
        assert np.all(img[red][:, 0] > 2.5 * img[red][:, 1]), kind
        assert np.all(img[green][:, 1] > 1.3 * img[green][:, 0]), kind
        cx, _ = sphere_disk(cam, centre)
        cols_red, cols_green = np.nonzero(red)[1] + 0.5, np.nonzero(green)[1] + 0.5
        if kind == "mirror":  # red on the image's left, green on its right: so are their reflections
            assert np.all(cols_red < cx) and np.all(cols_green > cx)
        else:  # through the ball they swap sides: the ball inverts what is behind it
            assert np.all(cols_red > cx) and np.all(cols_green < cx)
        # and the picture agrees on the whole: the half the prediction puts green in is greener
        disk = np.hypot(*(np.mgrid[0:h, 0:w][::-1] + 0.5 - sphere_disk(cam, centre)[:, None, None])) < 6
        left = disk & (np.mgrid[0:h, 0:w][1] + 0.5 < cx)
        right = disk & (np.mgrid[0:h, 0:w][1] + 0.5 > cx)
        g_over_r = lambda m: img[m][:, 1].sum() / img[m][:, 0].sum()  # noqa: E731
        assert (g_over_r(right) > g_over_r(left)) == (kind == "mirror")


@pytest.mark.cycles
def test_spheres_match_cycles_outside_the_caustic():
    cyc, a, b, (w, h) = reference("cornell_spheres")
    scene = open_blend(SPHERES)
    scene.radiosity.quality = "medium"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    ours = render(scene, w, h, samples=16)
    cam = preview_scene.camera_of(scene, scene.camera, w, h)
    lum = cyc.mean(-1)
    mask = (lum > 0.02 * lum.mean()) & (lum < 5.0)
    # the caustic: the floor under and behind the glass ball, and the ball itself, which
    # shows it; Whitted rays cannot carry light from the lamp through glass to a diffuse surface
    cx, cy = sphere_disk(cam, GLASS)
    fx, fy = sphere_disk(cam, GLASS - [0, 0, RADIUS])
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    r_px = abs(cy - fy)
    caustic = (np.hypot(xs - cx, ys - cy) < 1.15 * r_px) | (np.hypot(xs - fx, (ys - fy) * 2.0) < 2.0 * r_px)
    err = relative_error(ours, cyc, mask & ~caustic)
    print(f"mean relative error outside the caustic {err.mean():.4f} over {int((mask & ~caustic).sum())} pixels")
    assert err.mean() <= 0.10


def test_command_line_renders_png_and_exr(tmp_path, capfd):
    from core.formats.images import read_png
    cli = sys.modules[standalone.MODULE + ".addon.cli"]
    png, exr = tmp_path / "r.png", tmp_path / "r.exr"
    assert cli.command(["render", CORNELL, "-o", str(png), "--samples", "1", "--resolution", "64x48"]) == 0
    assert "nothing is baked yet" in capfd.readouterr().out  # said, and a draft bake used
    img = read_png(str(png))
    assert img.shape[:2] == (48, 64) and img[..., :3].max() > 200  # the lamp
    assert cli.command(["render", CORNELL, "-o", str(exr), "--samples", "2", "--resolution", "40x30",
                        "--sharp-shadows"]) == 0
    im = bpy.data.images.load(str(exr))
    assert tuple(im.size) == (40, 30) and im.is_float
    px = np.empty(40 * 30 * 4, np.float32)
    im.pixels.foreach_get(px)
    assert px.reshape(30, 40, 4)[..., :3].max() > 10  # linear: the lamp's radiance, not clipped at 1
    assert sorted(os.listdir(tmp_path)) == ["r.exr", "r.png"]  # no temporary left behind
    assert cli.command(["render", CORNELL, "-o", str(tmp_path / "r.gif")]) == 1
    assert "format" in capfd.readouterr().err


def test_no_camera_is_a_clear_error(tmp_path, capfd):
    cli = sys.modules[standalone.MODULE + ".addon.cli"]
    scene = open_blend(CORNELL)
    bpy.data.objects.remove(scene.camera)
    path = str(tmp_path / "nocam.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    assert cli.command(["render", path, "-o", str(tmp_path / "x.png")]) == 1
    err = capfd.readouterr().err
    assert "no camera" in err and "Add > Camera" in err
    assert not os.path.exists(tmp_path / "x.png")
    scene = open_blend(path)
    scene.render.engine = "RADIOSITY_PREVIEW"
    with pytest.raises(RuntimeError, match="camera"):
        bpy.ops.render.render()


def test_a_camera_inside_an_object_is_said_and_still_renders(capfd):
    scene = open_blend(CORNELL)
    bpy.ops.mesh.primitive_cube_add(size=0.2, location=scene.camera.location)
    img = render(scene, 32, 24, samples=1)
    assert "inside a closed mesh" in capfd.readouterr().out
    assert np.isfinite(img).all()


@pytest.mark.slow
def test_a_baked_lightmap_is_what_the_preview_shows(capfd):
    cyc, _, _, (w, h) = reference("cornell_box")
    scene = open_blend(CORNELL)
    s = scene.radiosity
    s.target, s.lightmap_size, s.lightmap_resolution, s.quality = "LIGHTMAP", "RESOLUTION", 512, "medium"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    # the lamp's emission material keeps showing its own light: it gets no hook
    assert bpy.data.materials["light"].node_tree.nodes.get("Radiosity Lightmap") is None
    assert bpy.data.materials["white"].node_tree.nodes.get("Radiosity Lightmap") is not None
    capfd.readouterr()
    img = render(scene, w, h, samples=16)
    out = capfd.readouterr().out
    assert "baked" not in out and "no light" not in out  # the lightmap was found, the lamp still lights
    lum = cyc.mean(-1)
    mask = (lum > 0.02 * lum.mean()) & (lum < 5.0)
    err = relative_error(img, cyc, mask).mean()
    print(f"lightmap preview: mean relative error {err:.4f}")
    # texel-sharp shadows: closer to Cycles than the 8 x 8 vertex grid of the colour attribute
    assert err <= 0.045


def test_render_border_renders_only_that_part():
    scene = open_blend(CORNELL)
    full = render(scene, 64, 48, samples=1)
    r = scene.render
    r.use_border, r.use_crop_to_border = True, True
    r.border_min_x, r.border_max_x, r.border_min_y, r.border_max_y = 0.25, 0.75, 0.5, 1.0
    import tempfile
    path = os.path.join(tempfile.mkdtemp(prefix="preview-"), "border.exr")
    r.filepath = path
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    im = bpy.data.images.load(path)
    assert tuple(im.size) == (32, 24)
    px = np.empty(32 * 24 * 4, np.float32)
    im.pixels.foreach_get(px)
    part = px.reshape(24, 32, 4)[..., :3]
    assert np.allclose(part, full[24:48, 16:48], rtol=1e-4, atol=1e-6)


@pytest.mark.slow
def test_the_passes_are_written(tmp_path):
    scene = open_blend(SPHERES)
    r = scene.render
    r.engine = "RADIOSITY_PREVIEW"
    r.resolution_x, r.resolution_y, r.resolution_percentage = 32, 32, 100
    if hasattr(r.image_settings, "media_type"):  # Blender 5 chooses multilayer as a media type
        r.image_settings.media_type = "MULTI_LAYER_IMAGE"
    r.image_settings.file_format = "OPEN_EXR_MULTILAYER"
    r.filepath = str(tmp_path / "passes.exr")
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    with open(tmp_path / "passes.exr", "rb") as f:
        header = f.read(4096)  # the channel list is in the header, as plain names
    for name in (b"Combined.R", b"Diffuse.R", b"Specular.R"):
        assert name in header, name


@pytest.mark.cycles
def test_the_material_hook_shows_the_baked_light():
    """EEVEE needs a GPU, which this machine lacks; Cycles evaluates the same node graph. The
    hook feeds an output targeted at EEVEE (Cycles keeps the user's shading); turned to
    Cycles for this test, every surface is an emission of (base colour x) the lightmap, so a
    Cycles render of the hooked scene must show what our bake says: the preview's own
    picture of that lightmap."""
    from tests.support.cycles_reference import converged_cycles
    scene = open_blend(CORNELL)
    s = scene.radiosity
    s.target, s.lightmap_size, s.lightmap_resolution, s.quality = "LIGHTMAP", "RESOLUTION", 256, "draft"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    ours = render(scene, 64, 64, samples=16)
    for mat in bpy.data.materials:
        for node in mat.node_tree.nodes if mat.node_tree else ():
            if node.type == "OUTPUT_MATERIAL" and node.get("radiosity_lightmap"):
                node.target = "CYCLES"
    converged_cycles(scene, 16)  # emission only: a few samples a pixel are exact but for edges
    scene.cycles.pixel_filter_type, scene.cycles.filter_width = "BOX", 1.0
    scene.render.engine = "CYCLES"
    import tempfile
    path = os.path.join(tempfile.mkdtemp(prefix="hook-"), "hook.exr")
    scene.render.filepath = path
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    im = bpy.data.images.load(path)
    px = np.empty(64 * 64 * 4, np.float32)
    im.pixels.foreach_get(px)
    shown = px.reshape(64, 64, 4)[..., :3].astype(np.float64)
    lum = ours.mean(-1)
    mask = (lum > 0.02 * lum.mean()) & (lum < 5.0)
    err = np.abs(shown[mask].mean(-1) - lum[mask]) / lum[mask]
    print(f"hooked scene in Cycles against the preview: median {np.median(err):.4f}, mean {err.mean():.4f}")
    assert np.median(err) < 0.02 and err.mean() < 0.05


def test_the_bake_a_preview_makes_on_the_fly_reports_progress_and_stops_on_cancel():
    """F12 on an unbaked scene bakes a draft first: RenderEngine.test_break (Esc) stops it, and
    its progress reaches the render's progress bar."""
    core = sys.modules[standalone.MODULE + ".core"]
    scene = open_blend(CORNELL)
    preview_scene._cache.clear()
    seen = []
    with pytest.raises(core.Cancelled):
        preview_scene.read(bpy.context.evaluated_depsgraph_get(), scene.camera, False,
                           lambda f, stage: seen.append(f), lambda: len(seen) > 2)
    assert len(seen) >= 3 and not preview_scene._cache
