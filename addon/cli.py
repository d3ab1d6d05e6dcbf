"""`blender -b -c radiosity ...` and `.venv/bin/radiosity ...`: one implementation.

    radiosity bake scene.blend -o baked.blend [--quality draft|medium|high] [--content
              COMBINED|LIGHT] [--attribute NAME] [--patch-size M] [--rays N]
              [--light-samples N] [--tolerance T] [--seed S] [--json]
              [--target attribute|lightmap] [--texel-density T | --resolution N]
              [--padding N] [--atlas shared|object] [--atlas-name NAME] [--reuse-uv | --no-reuse-uv]
              [--directional none|sh|dominant] [--probes none|volumes|grid]
              [--probe-grid MINX,MINY,MINZ,MAXX,MAXY,MAXZ,NX,NY,NZ]
              [--objects NAME,...] [--threads N] [--dry-run] [--cache DIR]
              [--cluster local:N|tcp://HOST:PORT]
    radiosity relight scene.blend -o relit.blend --cache DIR [--json]
    radiosity export scene.blend --dir DIR [--png rgbm|srgb] [--exposure E] [--exr half|float] [--json]
    radiosity render scene.blend -o out.png|out.exr [--samples N] [--resolution WxH]
              [--sharp-shadows] [--json]

Lengths on the command line are metres, whatever the file's unit scale: --patch-size M is
M / scale_length Blender units (what the panel's property holds); --texel-density is texels
per metre, as the panel's property is. --texel-density 0 picks the density from the surface
area. --padding is in texels.
"""
import argparse
import contextlib
import json
import os
import sys
import time

import bpy


def _parser():
    p = argparse.ArgumentParser(prog="radiosity", description="Bake radiosity into colour attributes or lightmaps")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bake", help="bake a .blend file and save the result")
    b.add_argument("input", help="the .blend file to bake")
    b.add_argument("-o", "--output", help="where to save the baked .blend (required unless --dry-run)")
    b.add_argument("--quality", choices=["draft", "medium", "high"])
    b.add_argument("--content", choices=["COMBINED", "LIGHT"])
    b.add_argument("--attribute")
    b.add_argument("--patch-size", type=float, help="largest patch edge in metres (the unit scale applies); "
                                                    "0: from the preset's patch count")
    b.add_argument("--rays", type=int, dest="rays_per_patch")
    b.add_argument("--light-samples", type=int)
    b.add_argument("--tolerance", type=float)
    b.add_argument("--seed", type=int)
    b.add_argument("--no-refine-gaps", action="store_true",
                   help="keep the preset's patches where surfaces nearly touch (faster, lets trapped light leak)")
    b.add_argument("--json", action="store_true", help="one JSON progress line per update on stdout")
    b.add_argument("--target", choices=["attribute", "lightmap"])
    size = b.add_mutually_exclusive_group()
    size.add_argument("--texel-density", type=float, help="lightmap texels per metre (the unit scale applies); "
                                                           "0: from the surface area")
    size.add_argument("--resolution", type=int, help="lightmap size in texels (square)")
    b.add_argument("--padding", type=int, help="lightmap texels between charts")
    b.add_argument("--directional", choices=["none", "sh", "dominant"],
                   help="directional lightmaps: sh, the L1 term per texel in three more images (x, y, z); "
                        "dominant, a dominant direction and rebalancing factor in one more (Unity's encoding)")
    b.add_argument("--probes", choices=["none", "volumes", "grid"],
                   help="light probes (L2 spherical harmonics) at every Light Probe Volume's grid points, or over "
                        "a grid (the file's, or --probe-grid)")
    b.add_argument("--probe-grid", help="MINX,MINY,MINZ,MAXX,MAXY,MAXZ,NX,NY,NZ: the probe grid's corners "
                                        "(metres: the unit scale applies) and probes per axis; implies --probes grid")
    b.add_argument("--atlas", choices=["shared", "object"], help="one lightmap for all, or one per object")
    b.add_argument("--atlas-name")
    b.add_argument("--reuse-uv", action=argparse.BooleanOptionalAction,
                   help="keep existing Lightmap UV maps, or unwrap anew (default: the file's setting)")
    b.add_argument("--objects", help="NAME,NAME,...: bake and write only these meshes; the others still "
                                     "block and reflect light")
    b.add_argument("--threads", type=int, help="worker threads (default: the file's setting, else as Blender "
                                               "renders: every logical core unless a fixed count is set)")
    b.add_argument("--dry-run", action="store_true",
                   help="print patches, rays, texels, the memory estimate and an expected time; bake nothing")
    b.add_argument("--cache", help="folder to keep the bake's transport (and a lightmap's gather) in, for "
                                   "`radiosity relight`")
    b.add_argument("--cluster", help="local:N: trace on a Dask cluster of N worker processes started here; "
                                     "tcp://HOST:PORT: on a running Dask scheduler's workers (needs dask and "
                                     "distributed)")
    rl = sub.add_parser("relight", help="re-solve a baked .blend with its new light values from a kept "
                                        "transport (no rays) and save the result")
    rl.add_argument("input", help="the .blend file, baked with --cache DIR and changed since")
    rl.add_argument("-o", "--output", required=True, help="where to save the relit .blend")
    rl.add_argument("--cache", required=True, help="the folder the bake kept its transport in")
    rl.add_argument("--json", action="store_true", help="print the result as one JSON line")
    e = sub.add_parser("export", help="write the lightmaps of a baked .blend for game engines")
    e.add_argument("input", help="a .blend baked with --target lightmap")
    e.add_argument("--dir", required=True, help="folder for the EXR/HDR/PNG files, lightmaps.json and scene.glb")
    e.add_argument("--png", choices=["rgbm", "srgb"], help="8-bit PNG encoding (default: the file's setting)")
    e.add_argument("--exposure", type=float, help="scale before the sRGB tone map")
    e.add_argument("--exr", choices=["half", "float"],
                   help="EXR pixels: half floats (what engines load) or full floats, both ZIP compressed "
                        "(default: the file's setting)")
    e.add_argument("--json", action="store_true", help="print the result as one JSON line")
    r = sub.add_parser("render", help="render the scene's camera with the ray-traced Radiosity Preview")
    r.add_argument("input", help="the .blend file to render (baked or not: a draft bake is made when it is not)")
    r.add_argument("-o", "--output", required=True, help="image file; its extension picks the format")
    r.add_argument("--samples", type=int, help="anti-aliasing samples per pixel")
    r.add_argument("--resolution", help="WxH in pixels (default: the scene's resolution and percentage)")
    r.add_argument("--sharp-shadows", action="store_true", help="sample the direct light per pixel")
    r.add_argument("--json", action="store_true", help="print the result as one JSON line")
    return p


class _Progress:
    def __init__(self, as_json):
        from .job import eta_text, time_left
        self.as_json = as_json
        self.last = 0.0
        self.started = time.perf_counter()
        self._left, self._text = time_left, eta_text

    def __call__(self, fraction, stage):
        now = time.monotonic()
        if now - self.last < 0.25 and fraction < 1:
            return
        self.last = now
        left = self._left(self.started, fraction) if fraction < 1 else 0.0
        if self.as_json:
            line = {"progress": round(fraction, 4), "stage": stage}
            if left is not None:
                line["seconds_left"] = round(left, 1)
            print(json.dumps(line), flush=True)
        else:
            bar = "#" * int(30 * fraction)
            eta = self._text(left) if fraction < 1 else ""
            print(f"\r[{bar:<30s}] {100 * fraction:5.1f} % {stage:<16s} {eta:<18s}", end="", file=sys.stderr,
                  flush=True)


def _fail(msg, as_json):
    if as_json:
        print(json.dumps({"error": msg}), flush=True)
    print(f"radiosity: {msg}", file=sys.stderr)
    return 1


def _check_output(path):
    folder = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(folder):
        return f"output folder {folder} does not exist"
    if not os.access(folder, os.W_OK):
        return f"cannot write to {folder}"
    return None


def _open_input(path):
    """Open the .blend at path; the reason it cannot be, or None."""
    if not os.path.isfile(path):
        return f"input file {path} does not exist"
    try:
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path), load_ui=False)
    except RuntimeError as exc:
        return f"cannot read {path}: {str(exc).strip()}"
    return None


def bake_command(args):
    from .job import BakeJob
    from .properties import metres_per_unit
    if not args.output and not args.dry_run:
        return _fail("give -o OUT.blend for the baked file (or --dry-run to bake nothing)", args.json)
    problem = _check_output(args.output) if os.path.isfile(args.input) and args.output else None
    problem = problem or _open_input(args.input)
    if problem:
        return _fail(problem, args.json)
    scene = bpy.context.scene
    s = scene.radiosity
    for name in ("patch_size", "texel_density"):
        value = getattr(args, name)
        if value is not None and not value >= 0:
            return _fail(f"--{name.replace('_', '-')} must be 0 or more, got {value}", args.json)
    if args.patch_size:  # metres -> Blender units, as the panel's property holds it
        args.patch_size /= metres_per_unit(scene)
    for name in ("quality", "seed"):
        if getattr(args, name) is not None:
            setattr(s, name, getattr(args, name))
    if args.attribute:
        s.attribute_name = args.attribute
    if args.target:
        s.target = args.target.upper()
    if args.content:  # for the target baked: --target's, else the file's
        if s.target == "LIGHTMAP":
            s.lightmap_content = args.content
        else:
            s.content = args.content
    if args.threads is not None:
        if args.threads < 1:
            return _fail(f"--threads must be at least 1, got {args.threads}", args.json)
        s.threads = args.threads
    if args.texel_density is not None:
        s.lightmap_size, s.texel_density = "DENSITY", args.texel_density
    if args.resolution is not None:
        if not 16 <= args.resolution <= 16384:
            return _fail(f"--resolution must be 16 to 16384 texels, got {args.resolution}", args.json)
        s.lightmap_size, s.lightmap_resolution = "RESOLUTION", args.resolution
    if args.padding is not None:
        s.padding = args.padding
    if args.directional:
        s.directional = args.directional.upper()
    if args.probes:
        s.probes = args.probes.upper()
    if args.probe_grid:
        try:
            v = [float(x) for x in args.probe_grid.split(",")]
            if len(v) != 9 or any(n != int(n) or n < 1 for n in v[6:]):
                raise ValueError
        except ValueError:
            return _fail(f"--probe-grid needs MINX,MINY,MINZ,MAXX,MAXY,MAXZ,NX,NY,NZ (whole counts of 1 or more), "
                         f"got {args.probe_grid!r}", args.json)
        k = metres_per_unit(scene)
        s.probes, s.probe_min, s.probe_max = "GRID", [x / k for x in v[:3]], [x / k for x in v[3:6]]
        s.probe_resolution = [int(n) for n in v[6:]]
    if args.atlas:
        s.atlas = "OBJECT" if args.atlas == "object" else "SHARED"
    if args.atlas_name:
        s.atlas_name = args.atlas_name
    if args.reuse_uv is not None:
        s.reuse_uv = args.reuse_uv
    if args.no_refine_gaps:
        s.refine_gaps = False
    if any(getattr(args, n) is not None for n in ("patch_size", "rays_per_patch", "light_samples", "tolerance")):
        s.use_advanced = True
        for n in ("patch_size", "rays_per_patch", "light_samples", "tolerance"):
            if getattr(args, n) is not None:
                setattr(s, n, getattr(args, n))
    only = None
    if args.objects is not None:
        only = {n.strip() for n in args.objects.split(",") if n.strip()}
        if not only:
            return _fail("--objects needs at least one object name", args.json)
    if only is not None and args.cache and not args.dry_run:
        done = _selected_from_cache(args, scene, only)
        if done is not None:
            return done
    if args.cluster and args.cache:
        return _fail("--cache keeps the form factors, which a --cluster bake leaves on the workers: bake without "
                     "--cluster to keep them", args.json)
    try:
        job = BakeJob(bpy.context, s, only=only)
    except (ValueError, MemoryError) as exc:  # MemoryEstimateError: the estimate says it would not fit
        return _fail(str(exc), args.json)
    if args.dry_run:
        return _dry_run(job, args.json)
    from ..core.cluster import ClusterError, connect
    # the cluster, if any, for the run alone: the result is the caller's after it
    with contextlib.ExitStack() as on_cluster:
        if args.cluster:
            try:
                on_cluster.enter_context(connect(args.cluster))
            except ClusterError as exc:
                return _fail(str(exc), args.json)
        for level, text in job.messages:
            print(f"{level.lower()}: {text}", file=sys.stderr)
        reported = len(job.messages)
        job._progress = _Progress(args.json)  # the job's progress hook, on this thread
        job.run()
    if not args.json:
        print(file=sys.stderr)
    if job.error is not None:
        if isinstance(job.error, (ValueError, MemoryError, ClusterError)):
            return _fail(str(job.error), args.json)
        return _fail(f"bake failed: {job.error!r}", args.json)
    written = job.finish()
    for level, text in job.messages[reported:]:
        print(f"{level.lower()}: {text}", file=sys.stderr)
    if args.cache:
        from . import relight
        relight.keep(job, scene)
        try:
            path, size = relight.save(job, relight.checked_cache_folder(args.cache), scene)
        except (OSError, ValueError) as exc:
            return _fail(f"cannot keep the transport in {args.cache}: {exc}", args.json)
        print(f"kept the transport in {path} ({size / 2**20:.1f} MiB)", file=sys.stderr)
    _save(args.output)
    summary = job.summary()
    if args.json:
        print(json.dumps({"done": True, "output": args.output, "meshes": written, **{
            k: job.result.stats[k] for k in ("patches", "rays", "iterations", "residual", "seconds")},
            "probes": 0 if job.probes is None else len(job.probes.positions),
            "read_seconds": job.read_seconds, "write_seconds": job.write_seconds}), flush=True)
    else:
        print(f"{summary}; wrote {len(written)} mesh(es) to {args.output}", file=sys.stderr)
    return 0


def _save(output):
    """Save the open file to output whole (a temporary file renamed over it)."""
    tmp = os.path.abspath(output) + ".tmp.blend"
    bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, compress=True)
    os.replace(tmp, os.path.abspath(output))


def relight_command(args):
    from . import relight
    problem = _check_output(args.output) if os.path.isfile(args.input) else None
    problem = problem or _open_input(args.input)
    if problem:
        return _fail(problem, args.json)
    scene = bpy.context.scene
    path = relight.cache_path(os.path.abspath(args.cache), scene)
    t0 = time.perf_counter()
    try:
        job = relight.job_from_cache(bpy.context, path)
        run = relight.Relight(bpy.context, job)
        run.run()
    except ValueError as exc:  # SceneChanged says what changed; a missing or foreign cache says so
        return _fail(f"cannot relight: {exc}", args.json)
    written = run.finish()
    for level, text in job.messages:
        print(f"{level.lower()}: {text}", file=sys.stderr)
    _save(args.output)
    seconds = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"done": True, "output": args.output, "meshes": written, "rays": 0,
                          "patches": run.result.stats["patches"], "iterations": run.result.stats["iterations"],
                          "seconds": seconds}), flush=True)
    else:
        print(f"{run.summary(seconds)} on {len(written)} mesh(es); saved {args.output}", file=sys.stderr)
    return 0


def _selected_from_cache(args, scene, only):
    """bake --objects with --cache: when the cached transport fits the scene and the settings,
    the selection is relit from it (no ray) and written alone; the exit code, or None to bake
    as usual (what did not fit is said)."""
    from . import relight
    path = relight.cache_path(os.path.abspath(args.cache), scene)
    if not os.path.isfile(path):
        return None
    t0 = time.perf_counter()
    try:
        job = relight.job_from_cache(bpy.context, path)
        why = relight.unfit_settings(job, scene.radiosity, only)
        run = relight.Relight(bpy.context, job) if why is None else None
    except ValueError as exc:
        why = str(exc)
    if why is None and run.reasons:
        why = "; ".join(run.reasons)
    if why is not None:
        print(f"info: the cached transport does not fit ({why}): tracing anew", file=sys.stderr)
        return None
    run.run()
    written = run.finish(only=only)
    _save(args.output)
    seconds = time.perf_counter() - t0
    text = (f"reused the cached transport ({run.result.stats['patches']} patches, no ray traced) for "
            f"{len(written)} selected mesh(es); saved {args.output}")
    if args.json:
        print(json.dumps({"done": True, "output": args.output, "meshes": written, "rays": 0, "reused": True,
                          "patches": run.result.stats["patches"], "seconds": seconds}), flush=True)
    else:
        print(text, file=sys.stderr)
    return 0


def _dry_run(job, as_json):
    """The job's estimate (BakeJob.estimate), printed; nothing baked, nothing saved."""
    for level, text in job.messages:
        print(f"{level.lower()}: {text}", file=sys.stderr)
    e = job.estimate()
    if as_json:
        print(json.dumps({"dry_run": True, **e}), flush=True)
    else:
        texels = f", {e['texels']:,} lightmap texels" if e["texels"] else ""
        texels += f", {e['probes']:,} light probes" if e["probes"] else ""
        print(f"{e['patches']:,} patches, {e['rays']:,} rays{texels}; about {e['bytes'] / 2**30:.2f} GiB; "
              f"about {e['seconds']:.0f} s on {e['threads']} thread(s) at {e['rays_per_second'] / 1e6:.1f} M "
              "rays/s measured here (nothing baked)", file=sys.stderr)
    return 0


def command(argv):
    """The registered CLI command: argv are the words after `-c radiosity`."""
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.command == "bake":
        return bake_command(args)
    if args.command == "relight":
        return relight_command(args)
    if args.command == "export":
        return export_command(args)
    if args.command == "render":
        return render_command(args)
    return 1


def export_command(args):
    from .lightmap.export import export_lightmaps
    problem = _open_input(args.input)
    if problem:
        return _fail(problem, args.json)
    s = bpy.context.scene.radiosity
    try:
        report = export_lightmaps(bpy.context, args.dir, (args.png or s.png_encoding).upper(),
                                  args.exposure if args.exposure is not None else s.png_exposure,
                                  (args.exr or s.exr_encoding).upper())
    except (ValueError, OSError) as exc:
        return _fail(str(exc), args.json)
    if args.json:
        print(json.dumps({"done": True, **report}), flush=True)
    else:
        print(f"wrote {len(report['files'])} files to {args.dir}", file=sys.stderr)
    return 0


FORMATS = {".png": "PNG", ".exr": "OPEN_EXR", ".hdr": "HDR", ".jpg": "JPEG", ".jpeg": "JPEG", ".tif": "TIFF",
           ".tiff": "TIFF"}


def render_command(args):
    from . import preview_scene, render_engine
    ext = os.path.splitext(args.output)[1].lower()
    if ext not in FORMATS:
        return _fail(f"cannot tell the image format of {args.output}: end it in "
                     + ", ".join(sorted(FORMATS)), args.json)
    problem = _check_output(args.output)
    if problem:
        return _fail(problem, args.json)
    size = None
    if args.resolution:
        try:
            size = tuple(int(x) for x in args.resolution.lower().split("x"))
            assert len(size) == 2 and min(size) >= 1
        except (ValueError, AssertionError):
            return _fail(f"--resolution must look like 640x480, got {args.resolution}", args.json)
    if args.samples is not None and not 1 <= args.samples <= 1024:
        return _fail(f"--samples must be 1 to 1024, got {args.samples}", args.json)
    problem = _open_input(args.input)
    if problem:
        return _fail(problem, args.json)
    scene = bpy.context.scene
    r = scene.render
    r.engine = render_engine.RadiosityPreviewEngine.bl_idname
    if size:
        r.resolution_x, r.resolution_y, r.resolution_percentage = size[0], size[1], 100
    if args.samples:
        scene.radiosity.preview_samples = args.samples
    if args.sharp_shadows:
        scene.radiosity.preview_sharp_shadows = True
    try:  # what the engine would refuse, said here with an exit code
        w, h = preview_scene.render_size(scene)
        preview_scene.camera_of(scene, scene.camera, w, h)
        preview_scene.border_region(scene, w, h)
    except ValueError as exc:
        return _fail(str(exc), args.json)
    r.image_settings.file_format = FORMATS[ext]
    if FORMATS[ext] in ("OPEN_EXR", "HDR"):
        r.image_settings.color_depth = "32"
    out = os.path.abspath(args.output)
    tmp = f"{os.path.splitext(out)[0]}.tmp-{os.getpid()}{ext}"
    r.filepath = tmp
    r.use_file_extension = False
    render_engine.LAST.clear()
    bpy.ops.render.render(write_still=True)
    if not os.path.isfile(tmp):
        return _fail("the render failed: " + (render_engine.LAST.get("error") or "see the messages above"), args.json)
    os.replace(tmp, out)
    stats = dict(render_engine.LAST.get("stats", {}))
    if args.json:
        print(json.dumps({"done": True, "output": args.output, **stats}), flush=True)
    else:
        print(f"rendered {args.output}: {stats.get('rays', 0):,} rays in {stats.get('seconds', 0):.2f} s "
              f"({stats.get('rays_per_second', 0) / 1e6:.2f} M rays/s)", file=sys.stderr)
    return 0
