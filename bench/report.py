"""The comparison report: our bake against Cycles on the same machine in the same run.

    .venv/bin/python -m bench.report [--quick]      (make bench / make bench-quick)

For each sample scene, our bake at each preset and Cycles' bake at increasing samples, each in
a fresh process (bench/measure.py) for its wall time, peak memory and RMS relative error
against the converged reference (bench/refs/), for colour attributes and for the Cornell
lightmap; the raw embreex ray rate against our form-factor and gather passes; a scaling
series (bench/level.py, 1k to 1M triangles) with each stage's time and the peak memory; and
the pictures. Writes bench/report.md, bench/report/*.png and bench/results/latest.json.
"""
import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path[:0] = [os.path.join(ROOT, "addon"), ROOT]

from bench.save import save_json  # noqa: E402

PICTURES = os.path.join(HERE, "report")
TARGETS = (0.05, 0.02, 0.01)

FULL = dict(scenes=("cornell_box", "lamp_room", "window_room", "cornell_spheres"), presets=("draft", "medium", "high"),
            cycles=(16, 64, 256, 1024, 4096), lightmap_cycles=(16, 64, 256, 1024),
            scaling=(1_000, 10_000, 100_000, 1_000_000))
QUICK = dict(scenes=("cornell_box",), presets=("draft", "medium"), cycles=(16, 64, 256),
             lightmap_cycles=(16, 64), scaling=(1_000, 10_000, 100_000))


def measure(*args):
    """Run bench/measure.py in a fresh process; its JSON result."""
    out = subprocess.run([sys.executable, "-m", "bench.measure", *map(str, args)], cwd=ROOT, capture_output=True,
                         text=True)
    for line in out.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT "):])
    raise RuntimeError(f"measure {args} failed:\n{out.stderr[-2000:]}")


def time_to_reach(points, target, extrapolate):
    """Seconds at which a curve of (seconds, error) points (more time, less error) reaches
    `target`, interpolated on log-log axes; below its last point, Cycles' curve is carried on
    as Monte Carlo error falls (time ~ error^-2, flagged), ours is not. (seconds, how)."""
    pts = sorted(points)
    if not pts:
        return None, "no data"
    if pts[0][1] <= target:
        return pts[0][0], "at its cheapest setting"
    for (t0, e0), (t1, e1) in zip(pts, pts[1:]):
        if e0 >= target >= e1 and e0 > 0 and e1 > 0 and e0 != e1:
            f = np.log(e0 / target) / np.log(e0 / e1)
            return float(np.exp(np.log(t0) + f * (np.log(t1) - np.log(t0)))), "interpolated"
    best = min(pts, key=lambda p: p[1])
    if extrapolate and best[1] > 0:
        return best[0] * (best[1] / target) ** 2, "extrapolated"
    return None, "not reached"


def curve_rows(kind, scene, presets, counts):
    if kind == "attribute":
        # Cycles' bakes at up to a quarter of the reference's samples: beyond that the
        # reference's own noise (one bake, not two) is a large part of what is measured
        from bench.refs import reference_path
        ref_samples = int(np.load(reference_path(f"{scene}_vertex.npz"))["samples"])
        counts = [n for n in counts if n <= ref_samples // 4]
    ours = {q: measure("ours", kind, scene, q) for q in presets}
    for q, r in ours.items():
        print(f"  ours {kind} {scene} {q}: {r['seconds']:.1f} s, {100 * r['error']:.2f} %, "
              f"{r['peak_bytes'] / 2**20:.0f} MiB", flush=True)
    cyc = {n: measure("cycles", kind, scene, n) for n in counts}
    for n, r in cyc.items():
        print(f"  Cycles {kind} {scene} {n}: {r['seconds']:.1f} s, {100 * r['error']:.2f} %, "
              f"{r['peak_bytes'] / 2**20:.0f} MiB", flush=True)
    reach = {}
    for target in TARGETS:
        t_o, how_o = time_to_reach([(r["seconds"], r["error"]) for r in ours.values()], target, False)
        t_c, how_c = time_to_reach([(r["seconds"], r["error"]) for r in cyc.values()], target, True)
        reach[f"{target:g}"] = dict(ours=t_o, ours_how=how_o, cycles=t_c, cycles_how=how_c,
                                    ratio=(t_o / t_c) if t_o and t_c else None)
    return dict(ours=ours, cycles={str(k): v for k, v in cyc.items()}, reach=reach)


def scaling(counts):
    import core
    from bench.level import level
    from core.common.memory import release_free
    rows = []
    for target in counts:
        v, t, a, e, rooms = level(target)
        scene = core.Scene(v, t, a, e)
        release_free()  # so that the peak counts what earlier levels freed and this one reuses
        r = core.bake(scene, "draft", seed=0)
        s = r.stats
        # embreex alone on this scene: does the tracing itself slow down as the scene grows?
        from bench.core_bench import raw_rate
        raw = raw_rate(scene, n_rays=1_000_000)
        rows.append(dict(triangles=len(t), rooms=rooms, patches=s["patches"], rays=s["rays"], seconds=s["seconds"],
                         raw_rays_per_second=raw, transport_rays_per_second=s["rays_per_second"],
                         transport_seconds=s["transport_seconds"], solve_seconds=s["solve_seconds"],
                         peak_bytes=s["peak_bytes"]))
        print(f"  level {len(t):,} triangles: {s['seconds']:.1f} s, {s['peak_bytes'] / 2**20:.0f} MiB", flush=True)
    # how each stage grows: the exponent k of time ~ triangles^k between neighbouring sizes
    for a_, b_ in zip(rows, rows[1:]):
        f = np.log(b_["triangles"] / a_["triangles"])
        b_["growth"] = {k: float(np.log(max(b_[k], 1e-9) / max(a_[k], 1e-9)) / f)
                        for k in ("seconds", "transport_seconds", "solve_seconds", "peak_bytes")}
    return rows


def raw_rates():
    """The core's medium Cornell bake against raw embreex on the same scene, in interleaved
    rounds (bench/core_bench.rate_rows: the machine's speed drifts, so each ratio is taken
    within its round and the median reported)."""
    import core
    from bench.core_bench import rate_rows
    from sample_blends.scenes import cornell_box
    v, t, a, e, _, _ = cornell_box()
    scene = core.Scene(v, t, a, e)
    core.bake(scene, "draft")
    med, _ = rate_rows(scene, reps=5)
    return dict(raw_two_threads=med["raw"], raw_own_rays=med["own"], transport_share=med["transport_share"],
                whole_share=med["whole_share"], whole_share_own=med["whole_share_own"],
                transport=med["raw"] * med["transport_share"], whole=med["raw"] * med["whole_share"])


GEOMETRY_SCENES = ("panel_gap", "box_contacts")


def _added_later(res, label):
    """Note in res that the rows `label` were made after the run, when (a later remake
    replaces the earlier note)."""
    notes = [n for n in res.get("added_later", []) if not n.startswith(label + " (")]
    res["added_later"] = notes + [f"{label} ({time.strftime('%Y-%m-%d %H:%M')})"]


def geometry():
    """The contact-and-gap scenes (bench/geometry.py, fresh process): their figures."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "geometry.json")
        out = subprocess.run([sys.executable, "-m", "bench.geometry", *GEOMETRY_SCENES, "--json", path], cwd=ROOT,
                             capture_output=True, text=True)
        if out.returncode != 0 or not os.path.exists(path):
            raise RuntimeError(f"bench.geometry failed:\n{out.stderr[-2000:]}")
        with open(path) as f:
            return json.load(f)


def geometry_lines(geo):
    """The report's section on the contact-and-gap scenes."""
    lines = ["## Contact and gaps (bench/geometry.py)", "",
             "panel_gap: a Cornell-like room whose white lamp panel hangs 1 mm under the ceiling; box_contacts: a box "
             "standing on a floor and one pushed against a wall. Ours at medium against two 2048-sample Cycles "
             "COMBINED bakes per corner (lit corners: over 2 % of the scene's mean), and the lightmap against two "
             "1024-sample DIFFUSE bakes on the same UVs.", "",
             "| scene | object | ours / Cycles | RMS per corner | reference noise | contact corners | ours there |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for scene, g in geo.items():
        for name, o in g["vertex"]["objects"].items():
            at = "-" if not o["contact"] else f"{o['ours_at_contact']:.3g}"
            lines.append(f"| {scene} | {name} | {o['ratio']:.3f} | {100 * o['rms']:.1f} % | "
                         f"{100 * o['reference_noise']:.1f} % | {o['contact']} | {at} |")
    lines += ["", "| scene | colour attributes s | patches | lightmap RMS | lightmap s |", "|---|---:|---:|---:|---:|"]
    for scene, g in geo.items():
        v, lm = g["vertex"], g.get("lightmap") or {}
        lm_rms = f"{100 * lm['rms']:.1f} %" if lm.get("rms") is not None else "-"
        lm_s = fmt_s(lm["seconds"]) if lm.get("seconds") is not None else "-"
        lines.append(f"| {scene} | {v['seconds']:.1f} | {v['patches']} | {lm_rms} | {lm_s} |")
    return lines + [""]


def fmt_s(x):
    return "-" if x is None else (f"{x:.1f}" if x >= 1 else f"{x:.2f}")


# what stops a goal the run does not meet, and what would meet it (measured outside the
# report: the commands are named)
GOAL_NOTES = {
    "attributes": "In cornell_spheres, against a reference made with Cycles' Filter Glossy off (at its default it "
                  "lost 13-15 % of the floor's light and three quarters of the caustic's peak), the objects' means "
                  "agree within 0.7 % and the caustic's focus within 0.8 %. Its corners' error is the crease "
                  "corners' noise: what their cosine rays see in the mirror and through the glass is bright and "
                  "rare. Rays aimed at the balls (core/common/lenses.py) and more rays at the corners with a ball "
                  "in front (lens_corner_rays: 8/3 x at medium, 8 x at high) take one medium bake to 1.50-1.80 % "
                  "over seeds 0-3 and one high bake to 0.93-1.02 % (`python -m bench.seeds cornell_spheres high "
                  "0,1,2,3`); 12 x at high gave 1.03 / 1.06 % at seeds 0 and 3, so what is left at high is no "
                  "longer those corners' noise but the patches' own noise and bias, about 0.7 %. What would take "
                  "it further (not tried): the patches' caustics found from the lamp's side, light traced from the "
                  "lamp through the balls onto the patches.",
    "lightmap": "The Cornell lightmap at medium is off by 2.07 % (seeds 1 and 2: 2.03 and 1.99 %, a /tmp script "
                "over tests.support.agreement.lightmap_agreement); with eight times the texels' rays and light "
                "samples 1.47 %, so its bias alone is about at the goal and the rest is the texels' own noise "
                "(about 1.45 % at medium). Of that bias, a fifth of the squared error lies in the 0.6 % of texels "
                "beside the open-bottomed blocks' footprints (8.5 % RMS there, ours 3 % bright on the mean; why "
                "is not found: the part under a block is black in both); the rest is the ceiling's band along "
                "the walls, 2 % bright over five texels (not the patches' means: four times the lightmap's "
                "patches leave it), and the walls' gradients. Sharing the texels' whole light instead of "
                "their light per free part gives 2.15 %; a sharing width of 1.3 texels everywhere instead of "
                "0.15 x the distance to what the texel sees gives 1.90 / 2.03 / 1.93 % at "
                "seeds 0 / 1 / 2, within the seeds' spread. 1.5 % at medium takes the noise to about 0.3 %: "
                "eight times the texels' rays reach 1.47 % for about five times the bake's time, or a denoiser "
                "that keeps the creases' steps could.",
    "scale": "The 1M level is a fine mesh: its 980k triangles are each a patch, far smaller than draft's "
             "1500 patches over the level would be, so each side casts draft's rays per unit area, not 128 "
             "(transport.side_rays: 16 a side), and the gaps' and footprints' refinement adds 760k patches "
             "(the ceilings round the lamps hung 1 cm below them, the props' footprints), 1.74 M in all; "
             "340 M rays. Its rooms share their walls back to back, and those walls take their rooms' light "
             "(core/common/contact.py). On the project's machine it takes 93-96 s and 1.62-1.70 GiB (single "
             "bakes in a fresh process and the series here). By stage: patches 19-21 s (the contact BVH, the "
             "gaps' probes, the free fractions), the sides' direct light 14 s, form factors 10 s, corners "
             "46-49 s (their geometry, their direct light, the crease corners' gather of 128 rays each at "
             "386k of the 669k corners, with the solve beside them), reconstruction 4 s. The peak lies at the "
             "reconstruction's end, on what the bake holds for a relight or a lightmap (the transport 0.8 GiB: "
             "F 206 MiB, the crease records 218 MiB, the near field's 166 MiB; the patches 160 MiB; the "
             "results 0.3 GiB); the corners' stage, with the solve's 0.58 GiB working set beside it, is about "
             "0.1 GiB below it. Over 120 s, the ray casting is what to cut (bench.core_bench, the rate goal); "
             "over 2 GB, the held records: the near field's as runs per corner, as the crease records are.",
    "rays": "The per-ray NumPy work (locating each hit's patch, keying the hits, the hit points' light samples) "
            "holds the GIL and costs about as much as the tracing itself (bench.core_bench); a crease corner's "
            "gather does more of it per ray than a patch's. In the lamp room's medium bake on one thread "
            "(cProfile of the crease gather, a /tmp script), embree's intersect and occlusion calls take 0.34 "
            "of the gather's 1.69 s; the light samples at the hits (Sources.sample_one, the lights' own "
            "sampling) 0.36 s and the close hits' paths (nearfield.follow) 0.61 s, each spread over a dozen "
            "NumPy calls with none above 0.12 s (the far hits on evenly lit sides take their side's mean "
            "direct light and cast no rays of their own there). 70 % would take those loops out of NumPy (a "
            "compiled kernel per stage), not a faster call here and there.",
    "first": "The lamp room's medium bake sits under 2 s on this machine, and its speed varies from day to "
             "day (1.7 to 2.6 s in whole runs of the report; its core bake 1.76-2.01 s over three bakes on a slow "
             "day, a /tmp script reading the progress callback). More than half of it is the crease corners' "
             "gather (684 corners x 1536 rays, 278 of them beside sides with close hits). Fewer rays there cost "
             "accuracy: half the rays at the corners beside close sides take the lamp room from 1.04 to 1.13 % "
             "and the window room from 1.65 to 2.06 % (`python -m bench.seeds`, the constant edited); its light "
             "samples' NumPy work is about as large as their tracing (bench.core_bench).",
}


def goals_lines(res):
    """The goals this report is held to, each with the figure the run reached."""
    att, lm, rr, sc = res["attribute"], res["lightmap"], res["rays"], res["scaling"]
    rows = []

    def row(goal, reached, met, key):
        rows.append((goal, reached, met, key))

    for scene, r in att.items():
        med, high = r["ours"].get("medium"), r["ours"].get("high")
        if med:
            row(f"{scene}: colour attributes at medium within 2 % RMS", f"{100 * med['error']:.2f} %",
                med["error"] <= 0.02, "attributes")
        if high:
            row(f"{scene}: colour attributes at high within 1 % RMS", f"{100 * high['error']:.2f} %",
                high["error"] <= 0.01, "attributes")
        for target, x in r["reach"].items():
            if float(target) <= 0.02:
                met = x["ratio"] is not None and x["ratio"] <= 0.1
                got = "not reached" if x["ours"] is None else f"{x['ratio']:.3f} x Cycles' time"
                row(f"{scene}: {100 * float(target):g} % in at most 0.1 x Cycles' time", got, met, "attributes")
    if "cornell_box" in lm and "medium" in lm["cornell_box"]["ours"]:
        e = lm["cornell_box"]["ours"]["medium"]["error"]
        row("Cornell lightmap 256 x 256 at medium within 1.5 % RMS", f"{100 * e:.2f} %", e <= 0.015, "lightmap")
    big = sc[-1]
    row(f"scaling level of {big['triangles']:,} triangles at draft in 120 s and 2 GB",
        f"{big['seconds']:.0f} s, {big['peak_bytes'] / 1e9:.2f} GB",
        big["triangles"] >= 900_000 and big["seconds"] <= 120 and big["peak_bytes"] <= 2 * 10**9, "scale")
    if rr.get("whole_share") is not None:
        row("whole bake at least 70 % of raw embreex's ray rate", f"{100 * rr['whole_share']:.0f} %",
            rr["whole_share"] >= 0.7, "rays")
    lamp = att.get("lamp_room", {}).get("ours", {}).get("medium")
    if lamp:
        row("a first bake (lamp room, ~2k triangles, default quality) in 2 s within 2 %",
            f"{lamp['seconds']:.2f} s, {100 * lamp['error']:.2f} %", lamp["seconds"] <= 2 and lamp["error"] <= 0.02,
            "first")
    real = os.path.join(HERE, "results", "real_scene.json")
    if os.path.exists(real):
        with open(real) as f:
            rs = json.load(f)
        for b in rs["bakes"]:
            if b["bake"].startswith("lightmap, default"):
                row(f"{rs['source']}: default lightmap bake in 10 min and 4 GB (`python -m bench.real_scene`)",
                    f"{b['seconds']:.0f} s, {b['peak_bytes'] / 1e9:.2f} GB",
                    b["rc"] == 0 and b["seconds"] <= 600 and b["peak_bytes"] <= 4 * 10**9, "first")
    lines = ["## Goals", "", "| goal | reached | met |", "|---|---|---|"]
    lines += [f"| {g} | {r} | {'yes' if m else 'no'} |" for g, r, m, _ in rows]
    unmet = dict.fromkeys(k for _, _, m, k in rows if not m and GOAL_NOTES.get(k))
    if unmet:
        lines += ["", "Where a goal is not met:", ""]
        lines += [f"- {GOAL_NOTES[k]}" for k in unmet]
    return lines + [""]


def write_report(res, args, seconds):
    from bench import report_plots
    lines = ["# Radiosity Baker against Cycles", "",
             f"Made by `python -m bench.report{' --quick' if args.quick else ''}` on "
             f"{time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores, in {seconds / 60:.1f} minutes; "
             "every figure of ours and of Cycles comes from this one run (bench/results/latest.json)"
             + (", but for rows added later: " + ", ".join(res["added_later"]) if res.get("added_later") else "")
             + ".", "",
             "Error is the RMS relative error against a converged Cycles reference (bench/refs/): per face "
             "corner for colour attributes (COMBINED), per texel for lightmaps at 256 x 256 (DIFFUSE, the "
             "reference's own noise taken out). Time is wall time of the whole bake, each in a fresh process; "
             "memory is that process's peak resident size (Blender included, about 0.3 GB of it).", ""]
    lines += goals_lines(res)
    headline = []
    for kind in ("attribute", "lightmap"):
        for scene, r in res[kind].items():
            lines += [f"## {scene}, {'colour attributes' if kind == 'attribute' else 'lightmap 256 x 256'}", "",
                      "| bake | seconds | peak MiB | RMS error |", "|---|---:|---:|---:|"]
            for q, o in r["ours"].items():
                lines.append(f"| ours, {q} | {fmt_s(o['seconds'])} | {o['peak_bytes'] / 2**20:.0f} | "
                             f"{100 * o['error']:.2f} % |")
            for n, o in r["cycles"].items():
                lines.append(f"| Cycles, {n} samples | {fmt_s(o['seconds'])} | {o['peak_bytes'] / 2**20:.0f} | "
                             f"{100 * o['error']:.2f} % |")
            lines += ["", "| error | our time s | Cycles' time s | ratio |", "|---:|---:|---:|---:|"]
            for target, x in r["reach"].items():
                c_note = " (extrapolated)" if x["cycles_how"] == "extrapolated" else ""
                o_note = " (not reached)" if x["ours"] is None else ""
                ratio = "-" if x["ratio"] is None else f"{x['ratio']:.3f}"
                lines.append(f"| {100 * float(target):g} % | {fmt_s(x['ours'])}{o_note} | {fmt_s(x['cycles'])}{c_note} "
                             f"| {ratio} |")
                if x["ratio"] is not None:
                    headline.append((kind, scene, target, x["ratio"]))
            lines.append("")
            lines += [f"![error against time]({os.path.relpath(report_plots.error_plot(kind, scene, r), HERE)})", ""]
    rr = res["rays"]
    lines += ["## Ray rates (Cornell box, two threads)", "",
              "Rays counted in the bake's stats over its wall time, against embreex alone on the same scene; "
              "medians of rounds that each measure both back to back (the machine's speed drifts)."
              if "transport_share" in rr else "", "",
              "| pass | M rays/s | share of raw |", "|---|---:|---:|",
              f"| raw embreex, incoherent rays | {rr['raw_two_threads'] / 1e6:.2f} | 100 % |"]
    if rr.get("raw_own_rays"):
        lines.append(f"| raw embreex, the bake's own gather rays | {rr['raw_own_rays'] / 1e6:.2f} | "
                     f"{100 * rr['raw_own_rays'] / rr['raw_two_threads']:.0f} % |")
    for name, key in (("bake, medium: the ray-casting stages", "transport"), ("bake, medium: the whole bake", "whole"),
                      ("lightmap gather and light (medium, its own process)", "gather")):
        if rr.get(key):
            lines.append(f"| {name} | {rr[key] / 1e6:.2f} | {100 * rr[key] / rr['raw_two_threads']:.0f} % |")
    lines.append("")
    sc = res["scaling"]
    lines += ["## Scaling series (bench/level.py, draft)", "",
              "| triangles | rooms | patches | rays | bake s | rays cast s | solve s after | peak MiB "
              "| form-factor M rays/s | raw embreex M rays/s |",
              "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in sc:
        lines.append(f"| {r['triangles']:,} | {r['rooms']} | {r['patches']:,} | {r['rays']:,} | {r['seconds']:.1f} | "
                     f"{r['transport_seconds']:.1f} | {r['solve_seconds']:.1f} | "
                     f"{r['peak_bytes'] / 2**20:.0f} | {r['transport_rays_per_second'] / 1e6:.2f} | "
                     f"{r['raw_rays_per_second'] / 1e6:.2f} |")
    lines += ["", "Growth exponent k (time ~ triangles^k) between neighbouring sizes:", "",
              "| from -> to | bake | rays cast | solve after | memory |", "|---|---:|---:|---:|---:|"]
    worst = None
    for a_, b_ in zip(sc, sc[1:]):
        g = b_["growth"]
        lines.append(f"| {a_['triangles']:,} -> {b_['triangles']:,} | {g['seconds']:.2f} "
                     f"| {g['transport_seconds']:.2f} "
                     f"| {g['solve_seconds']:.2f} | {g['peak_bytes']:.2f} |")
        for stage in ("transport_seconds", "solve_seconds"):
            # a stage under 5 % of the bake is timer noise, whatever its exponent
            if b_[stage] >= 0.05 * b_["seconds"] and (worst is None or g[stage] > worst[0]):
                worst = (g[stage], stage, a_["triangles"], b_["triangles"])
    names = dict(transport_seconds="the ray casting (direct light, form factors, corners)",
                 solve_seconds="the solve (what it adds after the last ray)")
    if worst is not None:
        verdict = ("grows faster than linearly" if worst[0] > 1.1 else "grows no faster than linearly")
        lines += ["", f"The fastest-growing stage is {names[worst[1]]}, k = {worst[0]:.2f} between "
                      f"{worst[2]:,} and {worst[3]:,} triangles: the bake {verdict}."]
        a_, b_ = sc[-2], sc[-1]
        lines += [f"Over that step embreex alone goes from {a_['raw_rays_per_second'] / 1e6:.2f} to "
                  f"{b_['raw_rays_per_second'] / 1e6:.2f} M rays/s and our form-factor pass from "
                  f"{a_['transport_rays_per_second'] / 1e6:.2f} to {b_['transport_rays_per_second'] / 1e6:.2f} "
                  f"M rays/s, with {b_['rays'] / b_['patches']:.0f} rays a patch against "
                  f"{a_['rays'] / a_['patches']:.0f}."]
        raw_drop = a_["raw_rays_per_second"] / b_["raw_rays_per_second"]
        ours_drop = a_["transport_rays_per_second"] / b_["transport_rays_per_second"]
        if raw_drop >= 0.7 * ours_drop:
            lines.append(f"The tracing itself slows down {raw_drop:.1f}x (ours {ours_drop:.1f}x): the BVH of a large "
                         "scene outgrows the caches, and incoherent rays pay for it; the NumPy work around the "
                         "rays is not what grows.")
        lines.append("")
    lines += [f"![time and memory against triangles]({os.path.relpath(report_plots.scaling_plot(sc), HERE)})", ""]
    if res.get("geometry"):
        lines += geometry_lines(res["geometry"])
    if res.get("pictures"):
        lines += ["## Side by side", "", res["pictures"]["caption"], "",
                  f"![ours, Cycles at equal time, the reference, our error]"
                  # the picture lies in bench/report/ wherever the run that made it stood
                  f"({os.path.relpath(report_plots.PICTURES, HERE)}/{os.path.basename(res['pictures']['path'])})", ""]
    with open(os.path.join(HERE, "report.md.tmp"), "w") as f:
        f.write("\n".join(lines))
    os.replace(os.path.join(HERE, "report.md.tmp"), os.path.join(HERE, "report.md"))
    return headline


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="one scene, fewer samples (about 3 minutes)")
    ap.add_argument("--from-json", action="store_true",
                    help="write report.md and the plots again from bench/results/latest.json, measuring nothing")
    ap.add_argument("--add-lightmaps", action="store_true",
                    help="measure the lightmap rows of scenes whose reference is new, into latest.json")
    ap.add_argument("--rates", action="store_true", help="measure the ray-rate rows again, into latest.json")
    ap.add_argument("--geometry", action="store_true",
                    help="measure the contact-and-gap scenes again, into latest.json")
    ap.add_argument("--scaling", action="store_true", help="measure the scaling series again, into latest.json")
    args = ap.parse_args()
    if args.from_json or args.add_lightmaps or args.rates or args.geometry or args.scaling:
        with open(os.path.join(HERE, "results", "latest.json")) as f:
            res = json.load(f)
        args.quick = res["plan"]["scenes"] == list(QUICK["scenes"])
        if args.add_lightmaps:
            plan = QUICK if args.quick else FULL
            for scene in plan["scenes"]:
                ref = "cornell_lightmap.npz" if scene == "cornell_box" else f"{scene}_lightmap.npz"
                if scene not in res["lightmap"] and os.path.exists(os.path.join(HERE, "refs", ref)):
                    print(f"lightmap: {scene}", flush=True)
                    res["lightmap"][scene] = curve_rows("lightmap", scene, plan["presets"], plan["lightmap_cycles"])
                    _added_later(res, f"lightmap {scene}")
            save_json("latest", res)
        if args.rates:
            gather = res["rays"].get("gather")
            res["rays"] = dict(raw_rates(), gather=gather)
            _added_later(res, "ray rates")
            save_json("latest", res)
        if args.geometry:
            res["geometry"] = geometry()
            _added_later(res, "contact and gaps")
            save_json("latest", res)
        if args.scaling:
            res["scaling"] = scaling(res["plan"]["scaling"])
            _added_later(res, "scaling series")
            save_json("latest", res)
        write_report(res, args, res["seconds"])
        print(f"wrote {os.path.join(HERE, 'report.md')} from bench/results/latest.json")
        return
    plan = QUICK if args.quick else FULL
    os.makedirs(PICTURES, exist_ok=True)
    t0 = time.perf_counter()
    res = dict(plan={k: list(v) for k, v in plan.items()}, attribute={}, lightmap={})
    for scene in plan["scenes"]:
        print(f"colour attributes: {scene}", flush=True)
        res["attribute"][scene] = curve_rows("attribute", scene, plan["presets"], plan["cycles"])
    for scene in plan["scenes"]:
        ref = "cornell_lightmap.npz" if scene == "cornell_box" else f"{scene}_lightmap.npz"
        if not os.path.exists(os.path.join(HERE, "refs", ref)):
            print(f"lightmap: {scene} has no reference in bench/refs/, left out", flush=True)
            continue
        print(f"lightmap: {scene}", flush=True)
        res["lightmap"][scene] = curve_rows("lightmap", scene, plan["presets"], plan["lightmap_cycles"])
    print("ray rates", flush=True)
    res["rays"] = raw_rates()
    lmed = res["lightmap"]["cornell_box"]["ours"].get("medium")
    res["rays"]["gather"] = lmed and lmed.get("gather_rays_per_second")
    print("scaling series", flush=True)
    res["scaling"] = scaling(plan["scaling"])
    print("contact and gaps", flush=True)
    res["geometry"] = geometry()
    print("pictures", flush=True)
    from bench import report_plots
    res["pictures"] = report_plots.side_by_side(res["attribute"]["cornell_box"])
    seconds = time.perf_counter() - t0
    res["seconds"] = seconds
    headline = write_report(res, args, seconds)
    res["headline"] = headline
    print(f"wrote {os.path.join(HERE, 'report.md')} and {save_json('latest', res)} in {seconds / 60:.1f} min")


if __name__ == "__main__":
    main()
