"""The converged Cycles references the benchmarks compare against, cached under bench/refs/.

    .venv/bin/python -m bench.refs [--samples 16384]     rebuild them all (about two hours)

They are the test suite's own references (bench/refs/ links to tests/data/, one copy of each):
per-corner COMBINED and DIFFUSE bakes of the four sample scenes, the Cornell lightmap (two
independent 8192-sample bakes whose difference is the reference's own noise; the rooms' have
two of 2048 samples, the spheres' two of 1024) and two camera renders of each Cornell box
(8192 samples; 4096 with the spheres).
tests/make_references.py makes them; this command runs it all.
"""
import argparse
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
REFS = os.path.join(HERE, "refs")


def reference_path(name):
    """bench/refs/<name>: the cached reference (a link into tests/data)."""
    path = os.path.join(REFS, name)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path} is missing: rebuild the references with `python -m bench.refs`")
    return path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=16384, help="Cycles samples for the colour-attribute references")
    args = ap.parse_args()
    make = [sys.executable, os.path.join(ROOT, "tests", "make_references.py")]
    # cornell_spheres' references follow light through glass and off the mirror (caustics
    # included), several times slower per sample: fewer samples for its lightmap and render
    for extra in (["--vertex", "cornell_box", "lamp_room", "window_room", "cornell_spheres",
                   "--samples", str(args.samples)],
                  ["--lightmap", "--samples", "8192"],
                  ["--lightmap", "lamp_room", "window_room", "--samples", "2048"],
                  ["--lightmap", "cornell_spheres", "--samples", "1024"],
                  ["--render", "cornell_box", "--samples", "8192"],
                  ["--render", "cornell_spheres", "--samples", "4096"]):
        subprocess.run(make + extra, check=True)


if __name__ == "__main__":
    main()
