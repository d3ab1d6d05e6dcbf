"""A Dask cluster for the bake's chunk runs.

    with core.cluster.connect("local:2") as cluster:   # or "tcp://host:8786"
        result = core.bake(scene)                      # its chunk runs go to the workers

While a Cluster is active, common.parallel.run_chunks hands it every chunk run: the work is
pickled once per run (pickling.py; its large arrays scattered to every worker once per
session), each task is one chunk, and the results come back in task order while the
caller's thread keeps reporting progress and polling cancel, as with threads. A run may keep
one field of its results on the workers (the form factors: RemoteCSR), so that no process
holds all of them. Dask reschedules the tasks of a worker that dies (and recomputes what it
held from the same inputs: the same result); a scheduler that goes away is a ClusterError.
"""
import contextlib
import itertools
import os
import sys
import time
import uuid

from ..common import parallel
from ..common.errors import Cancelled

LOST_AFTER = 5.0  # seconds without a scheduler before a run gives up
POLL = 0.2        # seconds between looks at cancel and progress


class ClusterError(RuntimeError):
    """The cluster cannot be reached or was lost: nothing the bake made is kept."""


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise ClusterError("baking on a cluster needs Dask: pip install 'radiosity-baker[distributed]' (or "
                           "pip install dask distributed) into the Python that runs the bake") from None
    return distributed


def _keep_malloc_dynamic():
    """Spawn local workers without MALLOC_TRIM_THRESHOLD_, which Dask sets by default: any of
    glibc's malloc variables set turns off its dynamic mmap threshold, every NumPy temporary
    over 128 KiB is then a fresh mapping to fault in, and the bake's array work runs at half
    speed (measured: 2x the compute seconds of the same chunks in this process)."""
    import dask
    import distributed  # noqa: F401  (its defaults into dask.config)
    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    if env.pop("MALLOC_TRIM_THRESHOLD_", None) is not None:
        dask.config.set({"distributed.nanny.pre-spawn-environ": env})


def _worker_module():
    """core.cluster.worker under the name workers import it by: the installed package's, or,
    where this core is another copy (the extension's), the same files under `core.` (with
    their folder on sys.path, which a local cluster's processes inherit)."""
    import importlib

    from . import pickling
    if pickling.PREFIX:
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        if root not in sys.path:
            sys.path.append(root)
    return importlib.import_module("core.cluster.worker")


class Cluster:
    """A connected Dask client (address "local:N": a cluster of N worker processes started
    here, one thread each; "tcp://host:port": a running scheduler)."""

    def __init__(self, address, timeout=10.0):
        distributed = _import_distributed()
        self.address, self._local = address, None
        self.worker = _worker_module()
        import importlib
        self.names = importlib.import_module(self.worker.__name__.replace(".worker", ".pickling"))
        self._shared = {}  # id(array) -> (array, token, future): what the workers hold
        self._ids = itertools.count()
        # per run: stage, tasks, the work's and the newly shared arrays' bytes, the results'
        # bytes, seconds; per product of the kept form factors: seconds and bytes each way
        self.runs, self.products = [], []
        try:
            if address.startswith("local:"):
                _keep_malloc_dynamic()
                try:
                    n = int(address[len("local:"):])
                except ValueError:
                    n = 0
                if n < 1:
                    raise ClusterError(f"--cluster local:N needs a number of worker processes of 1 or more, got "
                                       f"{address!r}")
                self._local = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                       dashboard_address=":0", silence_logs=40)
                self.client = distributed.Client(self._local, timeout=timeout)
            elif address.startswith("tcp://"):
                self.client = distributed.Client(address, timeout=timeout)
            else:
                raise ClusterError(f"a cluster is local:N or tcp://HOST:PORT, got {address!r}")
        except ClusterError:
            self._close_local()
            raise
        except (OSError, TimeoutError) as exc:
            self._close_local()
            raise ClusterError(f"cannot reach the Dask scheduler at {address}: start one (`dask scheduler`, then "
                               f"`dask worker {address}`) or check the address ({exc})") from None
        if not self.client.scheduler_info().get("workers") and self._local is None:
            self.client.wait_for_workers(1, timeout=timeout)

    def _close_local(self):
        if self._local is not None:
            self._local.close()
            self._local = None

    def close(self):
        with contextlib.suppress(Exception):
            self.client.close()
        self._close_local()
        self._shared.clear()

    @contextlib.contextmanager
    def active(self):
        """run_chunks hands this cluster its runs in the with block."""
        previous = parallel.set_cluster(self)
        try:
            yield self
        finally:
            parallel.set_cluster(previous)

    def workers(self):
        return len(self.client.scheduler_info().get("workers", {}))

    # ---- sharing ----
    def share(self, array):
        """A token for array, scattered to every worker the first time it is asked for."""
        got = self._shared.get(id(array))
        if got is not None and got[0] is array:
            return got[1]
        token = f"radiosity-array-{next(self._ids)}-{uuid.uuid4().hex[:8]}"
        future = self.scatter(array)
        self._shared[id(array)] = (array, token, future)
        return token

    def scatter(self, array):
        """array on every worker, as an aligned copy (pickling.AlignedArray)."""
        return self.client.scatter(self.names.AlignedArray(array), broadcast=True, hash=False)

    def _futures_of(self, tokens):
        by_token = {t: f for _, t, f in self._shared.values()}
        return {t: by_token[t] for t in tokens}

    # ---- chunk runs ----
    def run(self, tasks, work, tracker, stage, weights, span, keep=None):
        """work(task) for every task on the workers; results in task order. keep: a field of
        the results left on the workers, replaced by a RemotePiece in the results returned."""
        from . import pickling
        t0 = time.perf_counter()
        before = self.shared_bytes()
        blob, tokens = pickling.dumps_work(work, self.share)
        log = dict(stage=stage, tasks=len(tasks), work_bytes=len(blob), shared_bytes=self.shared_bytes() - before)
        stage_id = f"{stage}-{uuid.uuid4().hex}"
        shared = self._futures_of(tokens)
        submit = self.client.submit
        try:
            blob_f = self.client.scatter(blob, broadcast=True, hash=False)
            if keep is None:
                futures = [submit(self.worker.run_task, stage_id, blob_f, shared, t, pure=False) for t in tasks]
            else:
                both = [submit(self.worker.run_task_keeping, stage_id, blob_f, shared, t, keep, pure=False)
                        for t in tasks]
                futures = [submit(self.worker.first, f, pure=False) for f in both]
                kept = [submit(self.worker.second, f, pure=False) for f in both]
                sizes = [submit(self.worker.entries, f, pure=False) for f in kept]
            results = self._collect(futures, tracker, stage, weights, span, log)
            if keep is not None:
                from .remote_csr import RemotePiece
                counts = self._gather(sizes)
                for r, f, c in zip(results, kept, counts):
                    setattr(r, keep, RemotePiece(self, f, int(c)))
                del both
                log["kept_entries"] = int(sum(counts))
            log["seconds"] = time.perf_counter() - t0
            self.runs.append(log)
            return results
        except Cancelled:
            raise
        except ClusterError:
            raise
        except Exception as exc:
            if tracker.cancelled():  # what a cancel left behind (its futures cancelled) is the cancel
                raise Cancelled(f"bake cancelled during {stage}") from None
            if self._lost(exc):
                raise ClusterError(f"lost the Dask scheduler at {self.address} during {stage}: nothing was "
                                   "written") from None
            raise

    def _lost(self, exc=None):
        """Whether the scheduler is gone (or exc says the connection to it was lost)."""
        names = {type(exc).__name__} | {c.__name__ for c in type(exc).__mro__} if exc is not None else set()
        return self.client.status != "running" or bool(names & {"FuturesCancelledError", "CommClosedError"})

    def _gather(self, futures):
        return self.client.gather(futures)

    def shared_bytes(self):
        return sum(a.nbytes for a, _, _ in self._shared.values())

    def _collect(self, futures, tracker, stage, weights, span, log):
        from . import pickling
        distributed = _import_distributed()
        index = {f.key: k for k, f in enumerate(futures)}
        results = [None] * len(futures)
        total = float(sum(weights)) or 1.0
        done_w = 0.0
        pending = set(futures)
        since = None
        log["result_bytes"] = 0
        while pending:
            done = set()
            if self.client.status == "running":
                try:
                    done, pending = distributed.wait(pending, timeout=POLL, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    pass
            for f in done:
                k = index[f.key]
                data = f.result()
                log["result_bytes"] += len(data)
                results[k] = pickling.loads_result(data)
                done_w += weights[k]
            tracker.update(stage, span[0] + (span[1] - span[0]) * done_w / total)
            if tracker.cancelled():
                self.client.cancel(list(pending))
                raise Cancelled(f"bake cancelled during {stage}")
            if self.client.status != "running":
                since = since or time.monotonic()
                if time.monotonic() - since > LOST_AFTER:
                    raise ClusterError(f"lost the Dask scheduler at {self.address} during {stage}: nothing was "
                                       "written")
                time.sleep(POLL)
            else:
                since = None
        return results


@contextlib.contextmanager
def connect(address, timeout=10.0):
    """A Cluster at address, active for the with block, closed after it."""
    cluster = Cluster(address, timeout)
    try:
        with cluster.active():
            yield cluster
    finally:
        cluster.close()
