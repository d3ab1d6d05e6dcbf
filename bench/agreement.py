"""Agreement of the colour-attribute bake with Cycles on the sample scenes (the table in
docs/ACCURACY.md): `.venv/bin/python -m bench.agreement`."""
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [os.path.join(ROOT, "addon"), ROOT]


def main():
    import standalone
    standalone.load_extension()
    from tests.support.agreement import corner_agreement
    print("| scene | content | corner mean error | object means off by |")
    print("|---|---|---:|---|")
    for name in ("cornell_box", "lamp_room", "window_room", "cornell_spheres"):
        for content, key in (("COMBINED", "combined"), ("LIGHT", "diffuse")):
            ratios, err = corner_agreement(name, content, key)
            off = ", ".join(f"{k} {100 * abs(v - 1).max():.1f} %" for k, v in sorted(ratios.items()))
            print(f"| {name} | {content} | {100 * err:.2f} % | {off} |", flush=True)


if __name__ == "__main__":
    main()
