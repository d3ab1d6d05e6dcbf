"""Progress reporting and cancellation, polled only from the caller's thread."""
import threading
import time

from .errors import Cancelled


class Tracker:
    """Maps each stage's own 0..1 onto the whole bake's 0..1 and rate-limits the callbacks."""

    def __init__(self, progress=None, cancel=None, stages=()):
        self._progress = progress
        self._cancel = cancel
        total = float(sum(w for _, w in stages)) or 1.0
        self._start = {}
        acc = 0.0
        for name, w in stages:
            self._start[name] = (acc / total, w / total)
            acc += w
        self._last = -1.0
        self._shown = 0.0

    def __reduce__(self):
        # progress and cancel are the caller's: in another process a tracker is quiet
        return Tracker, ()

    def update(self, stage, fraction=0.0, force=False):
        if self._progress is None:
            return
        start, width = self._start.get(stage, (0.0, 0.0))
        now = time.monotonic()
        if force or now - self._last >= 0.1:
            self._last = now
            # never backwards: a stage's own fraction may be an estimate that dips (the
            # solve's comes from its residual, which a GMRES restart can raise)
            self._shown = max(self._shown, min(1.0, start + width * min(max(fraction, 0.0), 1.0)))
            self._progress(self._shown, stage)

    def cancelled(self):
        return bool(self._cancel is not None and self._cancel())

    def check(self, stage):
        if self.cancelled():
            raise Cancelled(f"bake cancelled during {stage}")


class StopFlag:
    """A Tracker's stand-in for work on another thread: callbacks stay on the caller's
    thread, so this one only records the fraction and raises Cancelled once stop is set."""

    def __init__(self, stop):
        self._stop = stop
        self.stage, self.fraction = None, 0.0

    def __reduce__(self):
        return Tracker, ()

    def update(self, stage, fraction=0.0, force=False):
        self.stage, self.fraction = stage, fraction

    def check(self, stage):
        if self._stop.is_set():
            raise Cancelled(f"bake cancelled during {stage}")


class Beside:
    """job(flag) on a thread of its own while the caller's thread does other work. The job
    polls flag (a StopFlag) where it would poll the tracker; result() waits for it on the
    caller's thread, passing its progress on and polling cancel; stop() ends it early."""

    def __init__(self, job):
        self._stop = threading.Event()
        self.done = threading.Event()  # set when the job has ended, however it ended
        self.flag = StopFlag(self._stop)
        self._out = self._err = None
        self._thread = threading.Thread(target=self._run, args=(job,), daemon=True)
        self._thread.start()

    def _run(self, job):
        try:
            self._out = job(self.flag)
        except BaseException as e:  # re-raised on the caller's thread by result()
            self._err = e
        finally:
            self.done.set()

    def result(self, tracker, stage):
        # the stage is reported even when the job is done already (the caller's progress
        # then still passes through it)
        tracker.update(stage, self.flag.fraction, force=True)
        tracker.check(stage)
        while self._thread.is_alive():
            self._thread.join(0.1)
            tracker.update(stage, self.flag.fraction)
            tracker.check(stage)
        if self._err is not None:
            raise self._err
        tracker.update(stage, 1.0, force=True)
        return self._out

    def stop(self):
        self._stop.set()
        self._thread.join()
