"""Baking on a Dask cluster of 2 worker processes on this machine (loopback only): the same
result as the local bake (colour attributes, a lightmap, probes; the core and the command
line), the form factors left on the workers, a worker killed mid-bake, a cancel, and a
scheduler that is not there or goes away."""
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("distributed")

import core  # noqa: E402
from core.cluster import Cluster, ClusterError, connect  # noqa: E402
from core.cluster.remote_csr import RemoteCSR  # noqa: E402
from core.probes import grid  # noqa: E402
from sample_blends.scenes import cornell_box  # noqa: E402

pytestmark = pytest.mark.slow
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

def _cornell():
    v, t, a, e, _, _ = cornell_box()
    return v, t, core.Scene(v, t, a, e)


def _same(a, b, rtol=1e-6):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    assert np.abs(a - b).max() <= rtol * max(np.abs(a).max(), 1e-300)


@pytest.fixture(scope="module")
def cluster():
    c = Cluster("local:2")  # each test makes it active where it bakes on it
    yield c
    c.close()


@pytest.fixture
def doomed():
    """A cluster of 2 for a test that kills one of its workers: the shared one would have to
    wait for the nanny's replacement, which has taken over three minutes on a loaded machine."""
    c = Cluster("local:2")
    yield c
    c.close()


def test_a_bake_lightmap_and_probes_on_the_cluster_equal_the_local_ones(cluster):
    v, t, scene = _cornell()
    u = core.unwrap([(v, t)], resolution=64, padding=2)
    args = (np.arange(len(t)), u.uv[0], u.chart[0], u.width, u.height)
    probe_points = grid.box_points((0.1, 0.1, 0.1), (0.45, 0.45, 0.45), (2, 2, 2))
    with cluster.active():
        remote = core.bake(scene, "draft", seed=4)
        remote_lm = core.bake_lightmap(remote, *args, seed=4, directional=True)
        remote_probes = core.bake_probes(remote, probe_points, seed=4)
        F = remote._transport.F_csr
        assert isinstance(F, RemoteCSR) and F.nnz > 0  # the caller holds none of F's entries
        with pytest.raises(ValueError, match="stay on the cluster's workers"):
            core.save_transport(remote, "unused.npz")
    from core.common import parallel
    assert not parallel.cluster_active()
    local = core.bake(scene, "draft", seed=4)
    for name in ("corner_radiance", "corner_irradiance", "patch_radiance", "triangle_radiance_back"):
        _same(getattr(remote, name), getattr(local, name))
    assert remote.stats["rays"] == local.stats["rays"]
    local_lm = core.bake_lightmap(local, *args, seed=4, directional=True)
    _same(remote_lm.irradiance, local_lm.irradiance)
    _same(remote_lm.l1, local_lm.l1)
    _same(remote_probes.sh, core.bake_probes(local, probe_points, seed=4).sh)


@pytest.mark.parametrize("when", ["form factors", "corners"])
def test_a_worker_killed_mid_bake_changes_nothing(doomed, when):
    """Killed while the form factors are traced, or after (its pieces of F lost and made
    again for the solve's products from the same inputs)."""
    _, _, scene = _cornell()
    pids = list(doomed.client.run(os.getpid).values())
    killed = threading.Event()

    def progress(fraction, stage):
        if stage == when and fraction > 0.1 and not killed.is_set():
            killed.set()
            os.kill(pids[0], signal.SIGKILL)

    with doomed.active():
        remote = core.bake(scene, "medium", seed=2, progress=progress)
    assert killed.is_set()
    _same(remote.corner_radiance, core.bake(scene, "medium", seed=2).corner_radiance)


def test_data_sent_as_a_worker_dies_reaches_another(doomed):
    """Sent while the scheduler still lists the worker just killed: each send lands whole on
    a live worker (a broadcast would never return: the scheduler's copying loop waits for the
    dead worker)."""
    pids = list(doomed.client.run(os.getpid).values())
    os.kill(pids[0], signal.SIGKILL)
    sent = [np.arange(1000.0) + k for k in range(20)]
    futures = [doomed.scatter(a) for a in sent]
    for a, f in zip(sent, futures):
        np.testing.assert_array_equal(np.asarray(f.result(timeout=60)), a)


def test_the_only_worker_killed_mid_bake_changes_nothing():
    """A cluster of one: its worker killed during the form factors takes every copy of the
    scene's arrays with it; they are scattered again to the new worker and the tasks not
    done are run again."""
    _, _, scene = _cornell()
    with connect("local:1") as c:
        pid = next(iter(c.client.run(os.getpid).values()))
        killed = threading.Event()

        def progress(fraction, stage):
            if stage == "form factors" and fraction > 0.15 and not killed.is_set():
                killed.set()
                os.kill(pid, signal.SIGKILL)

        remote = core.bake(scene, "draft", seed=5, progress=progress)
        assert killed.is_set() and any(r["resubmitted"] for r in c.runs)
    _same(remote.corner_radiance, core.bake(scene, "draft", seed=5).corner_radiance)


def test_a_cancel_stops_the_clusters_tasks(cluster):
    _, _, scene = _cornell()
    asked = []

    def cancel():
        return bool(asked) and time.monotonic() > asked[0]

    def progress(fraction, stage):
        if fraction > 0.05 and not asked:
            asked.append(time.monotonic())

    with cluster.active(), pytest.raises(core.Cancelled):
        core.bake(scene, "high", seed=1, progress=progress, cancel=cancel)
    stopped = time.monotonic() - asked[0]
    assert stopped < 3.0, stopped
    # within a few seconds nothing of it is left running on the workers
    end = time.monotonic() + 5
    while time.monotonic() < end and any(cluster.client.processing().values()):
        time.sleep(0.1)
    assert not any(cluster.client.processing().values())


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_no_scheduler_is_a_clear_error():
    port = _free_port()
    t0 = time.monotonic()
    with pytest.raises(ClusterError, match=f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}"):
        with connect(f"tcp://127.0.0.1:{port}", timeout=2):
            pass
    assert time.monotonic() - t0 < 15
    with pytest.raises(ClusterError, match="local:N needs"):
        with connect("local:zero"):
            pass


def test_a_scheduler_that_goes_away_is_a_clear_error(tmp_path):
    """`dask scheduler` and `dask worker` as a user starts them; the scheduler killed
    mid-bake ends the bake with a ClusterError."""
    port = _free_port()
    env = dict(os.environ, PYTHONPATH=ROOT)
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    sched = subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", str(port), "--dashboard-address", ":0"],
                             env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                               "--nthreads", "1", "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        _, _, scene = _cornell()
        with connect(f"tcp://127.0.0.1:{port}", timeout=30) as c:
            c.client.wait_for_workers(1, timeout=60)

            def progress(fraction, stage):
                if fraction > 0.1 and sched.poll() is None:
                    sched.kill()

            t0 = time.monotonic()
            with pytest.raises(ClusterError, match="lost the Dask scheduler"):
                core.bake(scene, "medium", seed=1, progress=progress)
            assert time.monotonic() - t0 < 60
    finally:
        for p in (worker, sched):
            p.kill()
            p.wait()
