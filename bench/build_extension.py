"""make build: download the pinned wheels the manifest lists, then build and validate one
extension zip per platform with Blender's own extension tool (shipped in the bpy wheel)."""
import os
import re
import subprocess
import sys
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def blender_tool():
    import importlib.util
    base = importlib.util.find_spec("bpy").submodule_search_locations[0]
    version = next(d for d in os.listdir(base) if re.fullmatch(r"\d+\.\d+", d))
    cli = os.path.join(base, version, "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")
    tags = os.path.join(base, version, "scripts", "modules", "_bpy_internal", "extensions", "tags.py")
    return cli, tags


def fetch_wheels(manifest):
    folder = os.path.join(ROOT, "wheels")
    os.makedirs(folder, exist_ok=True)
    for path in manifest["wheels"]:
        name = os.path.basename(path)
        if os.path.exists(os.path.join(folder, name)):
            continue
        dist, version, py, _, plat = name[:-4].split("-", 4)
        platform = plat.split(".")[-1]
        cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--only-binary=:all:",
               "--python-version", py[2:], "--platform", platform, "-d", folder,
               f"{dist}=={version}"]
        subprocess.run(cmd, check=True)
        if not os.path.exists(os.path.join(folder, name)):
            raise SystemExit(f"pip did not deliver {name}")


def main():
    with open(os.path.join(ROOT, "blender_manifest.toml"), "rb") as f:
        manifest = tomllib.load(f)
    fetch_wheels(manifest)
    cli, tags = blender_tool()
    out = os.path.join(ROOT, "dist")
    os.makedirs(out, exist_ok=True)
    subprocess.run([sys.executable, cli, "build", "--source-dir", ROOT, "--output-dir", out,
                    "--split-platforms"], check=True)
    zips = sorted(os.path.join(out, z) for z in os.listdir(out) if z.endswith(".zip"))
    for z in zips:
        subprocess.run([sys.executable, cli, "validate", f"--valid-tags={tags}", z], check=True)
    print("\n".join(zips))


if __name__ == "__main__":
    main()
