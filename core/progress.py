"""Progress reporting and cancellation, polled only from the caller's thread."""
import time


class Cancelled(Exception):
    """The caller's cancel() returned True; the bake stopped and returned nothing."""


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

    def update(self, stage, fraction=0.0, force=False):
        if self._progress is None:
            return
        start, width = self._start.get(stage, (0.0, 0.0))
        now = time.monotonic()
        if force or now - self._last >= 0.1:
            self._last = now
            self._progress(min(1.0, start + width * min(max(fraction, 0.0), 1.0)), stage)

    def cancelled(self):
        return bool(self._cancel is not None and self._cancel())

    def check(self, stage):
        if self.cancelled():
            raise Cancelled(f"bake cancelled during {stage}")
