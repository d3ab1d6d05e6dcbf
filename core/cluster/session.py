"""A Dask cluster for the bake's chunk runs.

    with core.cluster.connect("local:2") as cluster:   # or "tcp://host:8786"
        result = core.bake(scene)                      # its chunk runs go to the workers

While a Cluster is active, common.parallel.run_chunks hands it every chunk run: the work is
pickled once per run (pickling.py; its large arrays sent to the cluster once per session
and fetched by each worker once), each task is one chunk, and the results come back in
task order while the caller's thread keeps reporting progress and polling cancel, as with
threads. A run may keep one field of its results on the workers (the form factors:
RemoteCSR), so that no process holds all of them. Dask reschedules the tasks of a worker
that dies (and recomputes what it held from the same inputs: the same result); a scheduler
that goes away is a ClusterError.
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
REVIVALS = 3      # times a run's lost inputs are scattered again before it gives up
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


def _local_config():
    """For a local cluster: no active memory manager (see Cluster.__init__), and workers
    spawned without MALLOC_TRIM_THRESHOLD_, which Dask sets by default: any of glibc's
    malloc variables set turns off its dynamic mmap threshold, every NumPy temporary over
    128 KiB is then a fresh mapping to fault in, and the bake's array work runs at half
    speed (measured: 2x the compute seconds of the same chunks in this process)."""
    import dask
    import distributed  # noqa: F401  (its defaults into dask.config)
    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    dask.config.set({"distributed.nanny.pre-spawn-environ": env,
                     "distributed.scheduler.active-memory-manager.start": False})


def _installed(name):
    """core.cluster.<name> under the name workers import it by: the installed package's, or,
    where this core is another copy (the extension's), the same files under `core.` (with
    their folder on sys.path, which a local cluster's processes inherit)."""
    import importlib

    from . import pickling
    if pickling.PREFIX:
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        if root not in sys.path:
            sys.path.append(root)
    return importlib.import_module(f"core.cluster.{name}")


class Cluster:
    """A connected Dask client (address "local:N": a cluster of N worker processes started
    here, one thread each; "tcp://host:port": a running scheduler)."""

    def __init__(self, address, timeout=10.0):
        distributed = _import_distributed()
        self.address, self._local = address, None
        self.worker, self.names = _installed("worker"), _installed("pickling")
        # id(array) -> (array, token, future): what the workers hold, kept for the session
        # (each later run that reads an array finds it there)
        self._shared = {}
        # the works of runs whose kept results a lost worker's would be made again from
        self._kept_works = []
        self._ids = itertools.count()
        # per run: stage, tasks, the work's and the newly shared arrays' bytes, the results'
        # bytes, seconds; per product of the kept form factors: seconds and bytes each way
        self.runs, self.products = [], []
        try:
            if address.startswith("local:"):
                _local_config()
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
        # Dask's active memory manager drops the copies of scattered data that no task is
        # waiting for, down to one: the death of that one worker would then lose the scene.
        # Every worker keeps its copy (the runs read it, and a new worker fetches it from a peer)
        with contextlib.suppress(Exception):
            self.client.amm.stop()
        if not self.client.scheduler_info().get("workers") and self._local is None:
            try:
                self.client.wait_for_workers(1, timeout=timeout)
            except (OSError, TimeoutError):
                self.close()
                raise ClusterError(f"the Dask scheduler at {address} has no workers: start some (`dask worker "
                                   f"{address}`)") from None

    def _close_local(self):
        if self._local is not None:
            self._local.close()
            self._local = None

    def close(self):
        with contextlib.suppress(Exception):
            self.client.close()
        self._close_local()
        self._shared.clear()
        self._kept_works.clear()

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
        """array on one worker, as an aligned copy (pickling.AlignedArray)."""
        return self.put(self.names.AlignedArray(array))

    def put(self, value):
        """value on one worker; the others fetch it from there for their first task that reads
        it and keep their copy (the active memory manager is off). Never broadcast: Dask's
        broadcast replicates in a loop that does not end when a worker dies during it
        (dask/distributed#5704: the scheduler spins and the caller waits for ever). A worker
        that dies while it is sent fails the scatter until the scheduler has removed it:
        then it goes to another."""
        deadline = time.monotonic() + LOST_AFTER
        while True:
            try:
                return self.client.scatter(value, hash=False)
            except Exception:
                if self.client.status != "running" or time.monotonic() > deadline:
                    raise
                time.sleep(POLL)

    def _futures_of(self, tokens):
        by_token = {t: f for _, t, f in self._shared.values()}
        return {t: by_token[t] for t in tokens}

    # ---- chunk runs ----
    def run(self, tasks, work, tracker, stage, weights, span, keep=None):
        """work(task) for every task on the workers; results in task order. keep: a field of
        the results left on the workers, replaced by a RemotePiece in the results returned.
        When the inputs themselves were lost (every worker holding a shared array died), they
        are scattered again and the tasks not done yet submitted again."""
        from . import pickling
        t0 = time.perf_counter()
        before = self.shared_bytes()
        blob, tokens = pickling.dumps_work(work, self.share)
        log = dict(stage=stage, tasks=len(tasks), work_bytes=len(blob), shared_bytes=self.shared_bytes() - before,
                   result_bytes=0, resubmitted=0)
        stage_id = f"{stage}-{uuid.uuid4().hex}"
        results, kept = [None] * len(tasks), [None] * len(tasks)
        todo = list(range(len(tasks)))
        state = dict(done_w=0.0, total=float(sum(weights)) or 1.0)
        try:
            for attempt in range(REVIVALS + 1):
                blob_f = self.put(blob)
                shared = self._futures_of(tokens)
                futures = self._submit(stage_id, blob_f, shared, [tasks[k] for k in todo], keep)
                with contextlib.suppress(_LostInputs):
                    self._collect(todo, futures, results, kept, tracker, stage, weights, span, log, state)
                # what was kept of tasks done may have gone with the inputs it is made from
                for k, extra in enumerate(kept):
                    if extra is not None and any(f.status in ("cancelled", "lost", "error") for f in extra):
                        results[k] = kept[k] = None
                todo = [k for k in range(len(tasks)) if results[k] is None]
                if not todo:
                    break
                if attempt == REVIVALS:
                    raise ClusterError(f"the cluster kept losing the bake's data during {stage}: nothing was "
                                       "written")
                log["resubmitted"] += len(todo)
                state["done_w"] = sum(w for w, r in zip(weights, results) if r is not None)
                self._revive(tokens)
            if keep is not None:
                from .remote_csr import RemotePiece
                counts = self.client.gather([f[2] for f in kept])
                for r, f, c in zip(results, kept, counts):
                    setattr(r, keep, RemotePiece(self, f[1], int(c)))
                self._kept_works.append(blob_f)
                log["kept_entries"] = int(sum(counts))
            log["seconds"] = time.perf_counter() - t0
            self.runs.append(log)
            return results
        except (Cancelled, ClusterError):
            raise
        except Exception as exc:
            if tracker.cancelled():  # what a cancel left behind (its futures cancelled) is the cancel
                raise Cancelled(f"bake cancelled during {stage}") from None
            if self._lost(exc):
                raise ClusterError(f"lost the Dask scheduler at {self.address} during {stage}: nothing was "
                                   "written") from None
            raise

    def _submit(self, stage_id, blob_f, shared, tasks, keep):
        """Per task: the future of its pickled result, and with keep, (result, kept field,
        the kept field's entry count) futures."""
        submit, w = self.client.submit, self.worker
        if keep is None:
            return [(submit(w.run_task, stage_id, blob_f, shared, t, pure=False), None) for t in tasks]
        out = []
        for t in tasks:
            both = submit(w.run_task_keeping, stage_id, blob_f, shared, t, keep, pure=False)
            piece = submit(w.second, both, pure=False)
            out.append((submit(w.first, both, pure=False), (both, piece, submit(w.entries, piece, pure=False))))
        return out

    def _revive(self, tokens):
        """Scatter again the shared arrays of tokens that no worker holds any more."""
        for key, (array, token, future) in list(self._shared.items()):
            if token in tokens and future.status != "finished":
                self._shared[key] = (array, token, self.scatter(array))

    def _lost(self, exc=None):
        """Whether the scheduler is gone (or exc says the connection to it was lost)."""
        names = {type(exc).__name__} | {c.__name__ for c in type(exc).__mro__} if exc is not None else set()
        return self.client.status != "running" or bool(names & {"FuturesCancelledError", "CommClosedError"})

    def shared_bytes(self):
        return sum(a.nbytes for a, _, _ in self._shared.values())

    def _collect(self, todo, futures, results, kept, tracker, stage, weights, span, log, state):
        """Wait for futures (of tasks todo) and fill results and kept as they come, reporting
        progress and polling cancel; _LostInputs when a task's inputs are gone."""
        from . import pickling
        distributed = _import_distributed()
        index = {f.key: (k, extra) for k, (f, extra) in zip(todo, futures)}
        pending = {f for f, _ in futures}
        since = None
        while pending:
            done = set()
            if self.client.status == "running":
                try:
                    done, pending = distributed.wait(pending, timeout=POLL, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    pass
                except Exception:
                    # futures cancelled by the scheduler: their inputs are gone (or the scheduler is)
                    if self.client.status == "running" and not tracker.cancelled():
                        self.client.cancel(list(pending))
                        raise _LostInputs() from None
                    raise
            for f in done:
                k, extra = index[f.key]
                try:
                    data = f.result()
                except Exception:
                    if self.client.status == "running" and f.status in ("cancelled", "lost") \
                            and not tracker.cancelled():
                        self.client.cancel(list(pending))
                        raise _LostInputs() from None
                    raise
                log["result_bytes"] += len(data)
                results[k], kept[k] = pickling.loads_result(data), extra
                state["done_w"] += weights[k]
            tracker.update(stage, span[0] + (span[1] - span[0]) * state["done_w"] / state["total"])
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


class _LostInputs(Exception):
    """A run's tasks found their inputs gone from every worker."""


@contextlib.contextmanager
def connect(address, timeout=10.0):
    """A Cluster at address, active for the with block, closed after it."""
    cluster = Cluster(address, timeout)
    try:
        with cluster.active():
            yield cluster
    finally:
        cluster.close()
