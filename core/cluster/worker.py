"""What runs on a worker process: one chunk of a stage's work, and the products of the form
factors kept there. Workers import this as `core.cluster.worker` (the installed package,
or the caller's own folder on a local cluster)."""
import collections
import threading

import numpy as np

from . import pickling

_works = collections.OrderedDict()  # stage id -> its work, the last few stages read
_lock = threading.Lock()
KEEP_STAGES = 4


def _work(stage, blob, shared):
    with _lock:
        work = _works.get(stage)
        if work is None:
            work = pickling.loads_work(blob, shared)
            _works[stage] = work
            while len(_works) > KEEP_STAGES:
                _works.popitem(last=False)
        return work


def run_task(stage, blob, shared, task):
    """work(task) of a stage, its result pickled by the installed names."""
    return pickling.dumps_result(_work(stage, blob, shared)(task))


def run_task_keeping(stage, blob, shared, task, field):
    """As run_task, but result.<field> stays here: (the rest pickled, the field's value)."""
    result = _work(stage, blob, shared)(task)
    kept = getattr(result, field)
    setattr(result, field, None)
    return pickling.dumps_result(result), kept


def first(pair):
    return pair[0]


def second(pair):
    return pair[1]


def entries(piece):
    """A kept form-factor piece's entry count."""
    return len(piece.w)


def bundle(*pieces):
    """The form-factor pieces one worker holds, as one list (one product task per worker)."""
    return list(pieces)


def product(pieces, xf):
    """(rows, values): the pieces' F @ x summed on the rows they have (CSR.row_sums), x
    channels first, (k, n) float32."""
    parts = [p.row_sums(xf) for p in pieces]
    rows = np.concatenate([r for r, _ in parts])
    values = np.concatenate([v for _, v in parts])
    unique, inverse = np.unique(rows, return_inverse=True)
    out = np.zeros((len(unique), values.shape[1]))
    np.add.at(out, inverse, values)
    return unique, out
