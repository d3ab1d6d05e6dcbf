"""The chunk runner: a list of independent tasks on worker threads, with progress and cancel
polled from the caller's thread (embreex releases the GIL while it traces, so threads scale)."""
import itertools
import os
import queue
import threading

from .errors import Cancelled
from .memory import release_free

_cluster = None  # the core.cluster.Cluster run_chunks hands its runs to, or None: threads here


def set_cluster(cluster):
    """Hand run_chunks' runs to cluster (None: back to threads); returns the one before."""
    global _cluster
    previous, _cluster = _cluster, cluster
    return previous


def cluster_active():
    """Whether run_chunks' runs go to a cluster."""
    return _cluster is not None


def machine_threads():
    """The logical cores this process may run on (its CPU affinity where the OS tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def run_chunks(tasks, work, threads, tracker, stage, weight_of=None, span=(0.0, 1.0), grow=None, keep=None,
               local=False, trim_every=None):
    """Run work(task) for each task on `threads` worker threads; results in task order.
    While a cluster is set (set_cluster), the tasks run on its workers instead (core.cluster),
    and keep names a field of the results the workers hold on to (replaced by a reference);
    with local they stay on this machine's threads (work that costs less than shipping it).
    With grow (a threading.Event), one thread fewer until grow is set (another thread
    has a core busy until then). With trim_every, every that many finished tasks the memory
    freed meanwhile goes back to the system (memory.release_free): for work whose results
    stay while its temporaries go, which would otherwise keep the freed pages between them.

    The caller's thread keeps reporting progress and polling cancel; workers stop taking
    new chunks as soon as a cancel is seen, so a cancel lands within one chunk's time.
    Workers take the next task index from a shared counter and report through a queue, so
    the caller's thread does O(1) work per finished chunk (concurrent.futures.wait re-arms
    every pending future each time it wakes, and holds the GIL meanwhile)."""
    n = len(tasks)
    results = [None] * n
    if n == 0:
        return results
    weights = [1.0] * n if weight_of is None else [weight_of(t) for t in tasks]
    if _cluster is not None and not local:
        return _cluster.run(tasks, work, tracker, stage, weights, span, keep)
    total = float(sum(weights)) or 1.0
    stop = threading.Event()
    done = queue.SimpleQueue()
    next_task = itertools.count()
    taken = [0]
    lock = threading.Lock()

    def worker():
        while not stop.is_set():
            with lock:
                k = next(next_task)
                taken[0] = k + 1
            if k >= n:
                return
            try:
                results[k] = work(tasks[k])
            except BaseException as e:  # handed to the caller's thread, which re-raises it
                stop.set()
                done.put((k, e))
                return
            done.put((k, None))

    most = max(1, min(threads, n))
    first = most if grow is None or grow.is_set() else max(1, most - 1)
    pool = [threading.Thread(target=worker, daemon=True) for _ in range(first)]
    for t in pool:
        t.start()
    finished, done_w = 0, 0.0
    try:
        while finished < n:
            if len(pool) < most and grow.is_set() and taken[0] < n:
                pool.append(threading.Thread(target=worker, daemon=True))
                pool[-1].start()
            try:
                k, err = done.get(timeout=0.2 if len(pool) == most else 0.01)
            except queue.Empty:
                k, err = None, None
            if err is not None:
                raise err
            if k is not None:
                finished += 1
                done_w += weights[k]
                if trim_every and finished % trim_every == 0:
                    release_free()
            tracker.update(stage, span[0] + (span[1] - span[0]) * done_w / total)
            if tracker.cancelled():
                raise Cancelled(f"bake cancelled during {stage}")
    finally:
        stop.set()
        for t in pool:
            t.join()
    return results
