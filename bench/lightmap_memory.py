"""The lightmap pass's memory against its estimate: the Cornell box's lightmap at 256, 512
and 1024 texels square (medium; at 256 also directional), each in its own process, the peak
resident size over the process's size when bake_lightmap starts, next to
core.lightmap.gather.estimate_bytes; with the records it keeps for a relight, its time, and
the size of its irradiance as a half-float ZIP EXR against raw float32.

    .venv/bin/python -m bench.lightmap_memory
"""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

ONE = """
import sys, threading, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import core
from core.common.memory import resident_bytes
from core.lightmap.gather import estimate_bytes
from sample_blends.scenes import cornell_box
size, directional = int(sys.argv[2]), sys.argv[3] == "1"
v, t, a, e, _, _ = cornell_box()
res = core.bake(core.Scene(v, t, a, e), "medium", seed=1)
u = core.unwrap([(v, t)], resolution=size, padding=2)
base = peak = resident_bytes()
done = threading.Event()
def sample():
    global peak
    while not done.is_set():
        peak = max(peak, resident_bytes())
        time.sleep(0.01)
watcher = threading.Thread(target=sample)
watcher.start()
t0 = time.perf_counter()
lm = core.bake_lightmap(res, np.arange(len(t)), u.uv[0], u.chart[0], u.width, u.height, memory_limit=1 << 50,
                        directional=directional)
seconds = time.perf_counter() - t0
done.set()
watcher.join()
s = lm.stats
est = estimate_bytes(s["texels"], u.width, u.height, s["gather_rays"], keep=s["kept"], directional=directional)
used = max(peak - base, 1)
kept = 0
if lm.kept is not None:
    for g in lm.kept.gather:
        kept += sum(a.nbytes for a in (g.texel, g.side, g.count, g.slope) if a is not None)
        kept += sum(a.nbytes for a in g.bounce if a is not None)
from core.formats import images
exr = len(images.exr_bytes(lm.irradiance)), len(images.exr_bytes(lm.irradiance, half=False, zip_compression=False))
print(f"| {size}{' directional' if directional else ''} | {s['texels']:,} | {used / 2**20:.0f} | {est / 2**20:.0f} "
      f"| {est / used:.2f} | {kept / 2**20:.0f} | {seconds:.1f} | {exr[0] / 2**20:.2f} / {exr[1] / 2**20:.2f} |")
"""


def main():
    print("| size | texels | peak over start MiB | estimate MiB | estimate / peak | kept for relight MiB "
          "| seconds | EXR half ZIP / float raw MiB |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for size, directional in ((256, 0), (256, 1), (512, 0), (1024, 0)):
        out = subprocess.run([sys.executable, "-c", ONE, ROOT, str(size), str(directional)], capture_output=True,
                             text=True, check=True).stdout
        print(out.strip().splitlines()[-1], flush=True)


if __name__ == "__main__":
    main()
