"""The report's pictures (matplotlib, from requirements-bench.txt): error against time on
log-log axes, time and memory against triangles, and ours | Cycles at equal time | the
reference | our error, side by side."""
import os
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
PICTURES = os.path.join(HERE, "report")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, name):
    os.makedirs(PICTURES, exist_ok=True)
    path = os.path.join(PICTURES, name)
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    os.replace(tmp, path)
    return path


def error_plot(kind, scene, r):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    o = sorted((v["seconds"], v["error"], q) for q, v in r["ours"].items())
    c = sorted((v["seconds"], v["error"], n) for n, v in r["cycles"].items())
    ax.loglog([p[0] for p in c], [100 * p[1] for p in c], "o-", color="#666666", label="Cycles")
    for t, e, n in c:
        ax.annotate(f"{n}", (t, 100 * e), textcoords="offset points", xytext=(4, 4), fontsize=7, color="#666666")
    ax.loglog([p[0] for p in o], [100 * p[1] for p in o], "s-", color="#c0392b", label="ours")
    for t, e, q in o:
        ax.annotate(q, (t, 100 * e), textcoords="offset points", xytext=(4, -10), fontsize=7, color="#c0392b")
    for target in (5, 2, 1):
        ax.axhline(target, color="#dddddd", lw=0.8, zorder=0)
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel("RMS relative error (%)")
    ax.set_title(f"{scene}: {'colour attributes' if kind == 'attribute' else 'lightmap'}")
    ax.legend()
    path = _save(fig, f"error_{kind}_{scene}.png")
    plt.close(fig)
    return path


def scaling_plot(rows):
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    T = [r["triangles"] for r in rows]
    for key, label in (("seconds", "whole bake"), ("transport_seconds", "rays cast"),
                       ("solve_seconds", "solve after the last ray")):
        a.loglog(T, [max(r[key], 1e-3) for r in rows], "o-", label=label)
    lin = np.array(T, float) / T[0] * rows[0]["seconds"]
    a.loglog(T, lin, ":", color="#999999", label="linear")
    a.set_xlabel("triangles")
    a.set_ylabel("seconds")
    a.legend(fontsize=7)
    b.loglog(T, [r["peak_bytes"] / 2**20 for r in rows], "o-", color="#8e44ad")
    b.set_xlabel("triangles")
    b.set_ylabel("peak NumPy memory (MiB)")
    fig.suptitle("scaling series (draft)")
    path = _save(fig, "scaling.png")
    plt.close(fig)
    return path


def _srgb(x):
    c = np.clip(x, 0, 1)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def side_by_side(attribute_result):
    """Ours | Cycles at our wall time | the reference | our error, on the Cornell box."""
    from bench.report import measure
    npz = os.path.join(tempfile.mkdtemp(prefix="report-"), "pictures.npz")
    info = measure("picture", "-", "cornell_box", npz)
    d = np.load(npz)
    ours, cyc, ref = d["ours"], d["cycles"], d["reference"]
    lum = ref.mean(-1)
    mask = (lum > 0.02 * lum.mean()) & (lum < 5.0)

    def err(x):
        e = np.zeros(lum.shape)
        e[mask] = np.abs(x[mask].mean(-1) - lum[mask]) / lum[mask]
        return e

    plt = _plt()
    fig, axes = plt.subplots(1, 5, figsize=(13, 3.0))
    e_o, e_c = err(ours), err(cyc)
    panels = [(_srgb(ours), f"ours: {info['seconds']:.1f} s, mean error {100 * e_o[mask].mean():.1f} %"),
              (_srgb(cyc), f"Cycles {info['cycles_samples']} samples: {info['cycles_seconds']:.1f} s, "
                           f"{100 * e_c[mask].mean():.1f} %"),
              (_srgb(ref), "reference (Cycles, 16384 samples)")]
    for ax, (img, title) in zip(axes, panels):
        ax.imshow(img, origin="lower")
        ax.set_title(title, fontsize=7)
        ax.axis("off")
    for ax, e, title in ((axes[3], e_o, "our error"), (axes[4], e_c, "Cycles' error")):
        im = ax.imshow(100 * e, origin="lower", cmap="magma", vmin=0, vmax=20)
        ax.set_title(title + " (0-20 %)", fontsize=7)
        ax.axis("off")
    fig.colorbar(im, ax=axes[3:], fraction=0.03)
    path = _save(fig, "side_by_side.png")
    plt.close(fig)
    caption = (f"The Cornell box from its camera, 128 x 128: our medium bake previewed from its colour attribute "
               f"({info['seconds']:.1f} s, bake and render), Cycles given the same time ({info['cycles_samples']} "
               f"samples, {info['cycles_seconds']:.1f} s), the converged reference, and the two errors.")
    return dict(path=path, caption=caption, **info)
