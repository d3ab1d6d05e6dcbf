"""make demo: bake the Cornell box through core, print its stats, write out/cornell_box.ply."""
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import core  # noqa: E402
from core.meshio import write_ply  # noqa: E402
from sample_blends.scenes import cornell_box  # noqa: E402


def main(quality="medium"):
    v, t, albedo, emission, _, _ = cornell_box()
    scene = core.Scene(v, t, albedo, emission)
    last = [0.0]

    def progress(fraction, stage):
        if time.monotonic() - last[0] > 0.5 or fraction >= 1:
            last[0] = time.monotonic()
            print(f"\r  {stage:<14s} {100 * fraction:5.1f} %", end="", file=sys.stderr, flush=True)

    result = core.bake(scene, quality, seed=0, progress=progress)
    print(file=sys.stderr)
    s = result.stats
    print(f"Cornell box, quality {quality}: {s['patches']} patches, {s['rays']:,} rays, "
          f"{s['iterations']} iterations, residual {s['residual']:.1e}")
    print(f"  {s['seconds']:.2f} s ({s['rays_per_second'] / 1e6:.2f} M rays/s), peak {s['peak_bytes'] / 2**20:.0f} MiB")
    print("  reflected power (W, RGB): " + ", ".join(f"{x:.4f}" for x in s["reflected_power"]))
    out = os.path.join(ROOT, "out", "cornell_box.ply")
    write_ply(out, v, t, result.corner_radiance)
    print(f"  wrote {os.path.relpath(out, ROOT)} (corner colours, 8-bit sRGB)")


if __name__ == "__main__":
    main(*sys.argv[1:])
