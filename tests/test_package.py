"""The built extension zips (make build): valid manifests, right wheels, and the linux-x64 zip
installed into a clean user folder bakes, so the zip itself is what is tested."""
import os
import subprocess
import sys
import zipfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIST = os.path.join(ROOT, "dist")
PLATFORMS = {"linux_x64": "manylinux", "windows_x64": "win_amd64", "macos_arm64": "macosx"}
sys.path.insert(0, os.path.join(ROOT, "bench"))
from build_extension import blender_tool  # noqa: E402


def zip_for(platform):
    path = os.path.join(DIST, f"radiosity_baker-0.1.0-{platform}.zip")
    assert os.path.exists(path), f"{path} is missing: run `make build` first"
    return path


@pytest.mark.parametrize("platform", sorted(PLATFORMS))
def test_zip_validates_and_holds_its_platform_wheels(platform):
    path = zip_for(platform)
    cli, tags = blender_tool()
    p = subprocess.run([sys.executable, cli, "validate", f"--valid-tags={tags}", path],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    names = zipfile.ZipFile(path).namelist()
    wheels = [n for n in names if n.endswith(".whl")]
    assert len(wheels) == 4  # embreex and xatlas for cp311 and cp313
    assert all(PLATFORMS[platform] in w for w in wheels)
    for py in ("cp311", "cp313"):
        assert any(w.startswith(f"wheels/embreex-4.4.0.post1-{py}") for w in wheels)
        assert any(w.startswith(f"wheels/xatlas-0.0.11-{py}") for w in wheels)
    assert "core/radiosity/transport.py" in names and "addon/operators.py" in names
    assert not any(n.startswith(("tests/", "bench/", ".venv", "examples/")) for n in names)


def test_linux_zip_installs_into_a_clean_user_folder_and_bakes(tmp_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    p = subprocess.run([sys.executable, os.path.join(ROOT, "tests", "install_from_zip.py"), zip_for("linux_x64"),
                        os.path.join(ROOT, "sample_blends", "cornell_box.blend")],
                       capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert "BAKED-WITH-ZIP" in p.stdout
    assert str(tmp_path / "user") in p.stdout  # it ran the installed copy, not this tree
    site = tmp_path / "user" / "extensions" / ".local" / "lib" / "python3.11" / "site-packages"
    assert (site / "embreex").is_dir()


@pytest.mark.slow
def test_pip_installs_the_core_alone_with_its_dependencies_and_the_distributed_extra(tmp_path):
    """`pip install .` (here a wheel built from the tree, installed without its dependencies
    into a folder of its own) gives the package `core`, which bakes in a Python that has
    numpy, embreex and xatlas and no Blender; its metadata names them and the extra."""
    wheels = tmp_path / "wheels"
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), ROOT],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    (wheel,) = wheels.iterdir()
    names = zipfile.ZipFile(wheel).namelist()
    assert "core/cluster/worker.py" in names and not any(n.startswith(("addon/", "tests/")) for n in names)
    meta = zipfile.ZipFile(wheel).read(next(n for n in names if n.endswith("METADATA"))).decode()
    for need in ("Requires-Dist: numpy", "Requires-Dist: embreex", "Requires-Dist: xatlas",
                 "Provides-Extra: distributed", 'Requires-Dist: distributed>=2024.1; extra == "distributed"'):
        assert need in meta
    target = tmp_path / "site"
    p = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                        str(wheel)], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    code = ("import sys, core, numpy as np\n"
            "assert 'bpy' not in sys.modules\n"
            "v = np.array([[0,0,0],[1,0,0],[0,1,0],[1,1,0]], float); t = np.array([[0,1,2],[1,3,2]])\n"
            "r = core.bake(core.Scene(v, t, sky=1.0), 'draft')\n"
            "print(core.__file__, float(r.corner_irradiance.mean()))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=str(tmp_path),
                       env=dict(os.environ, PYTHONPATH=str(target)))
    assert p.returncode == 0, p.stdout + p.stderr
    where, light = p.stdout.split()
    assert where.startswith(str(target)) and abs(float(light) - 1.0) < 1e-6  # a uniform sky of 1: E/pi = 1
