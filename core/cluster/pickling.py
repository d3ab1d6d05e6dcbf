"""How a chunk run's work travels to the workers.

The work is a callable (often a closure over a bake's arrays) pickled by cloudpickle, with
three changes:
- every NumPy array of SHARE_BYTES or more becomes a reference to a copy scattered to the
  workers once per cluster session (the scene, the patches, the sample tables are shared by
  every stage that reads them);
- the core's functions and classes are named as the installed package names them (`core.`):
  inside Blender the core is the extension's own copy (`bl_ext.<repo>.<extension>.core`),
  which a worker process does not have;
- a progress Tracker travels as a quiet one (progress is the caller's to report), and a
  RayCaster as the scene it needs, its BVH built once per worker process (rays.py).
Results come back pickled the same way and are read with the names turned back.
"""
import io
import operator
import pickle
import threading
import types

import cloudpickle
import numpy as np

SHARE_BYTES = 1 << 18

# "bl_ext.x.y." inside Blender, "" where the core is the installed package
PREFIX = __name__[: -len("core.cluster.pickling")]

_local = threading.local()  # the worker-side {token: array} while a work is being read


def shared_array(token):
    """An array scattered ahead of the work (the worker's side of a shared reference)."""
    return _local.shared[token]


def _core_name(module):
    return module[len(PREFIX):] if PREFIX and module.startswith(PREFIX + "core") else None


class WorkPickler(cloudpickle.Pickler):
    """cloudpickle with the changes above; share(array) -> token scatters an array."""

    def __init__(self, file, share):
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self.share = share
        self.tokens = set()

    def reducer_override(self, obj):
        if isinstance(obj, np.ndarray) and obj.nbytes >= SHARE_BYTES and obj.dtype != object:
            token = self.share(obj)
            self.tokens.add(token)
            return shared_array_by_name(), (token,)
        if isinstance(obj, (type, types.FunctionType)):
            name = _core_name(obj.__module__ or "")
            qual = obj.__qualname__
            if name is not None and "<" not in qual:
                import importlib
                return operator.attrgetter(qual), (importlib.import_module(name),)
        return super().reducer_override(obj)


def shared_array_by_name():
    """shared_array as the workers import it."""
    if not PREFIX:
        return shared_array
    import importlib
    return importlib.import_module("core.cluster.pickling").shared_array


def restore_array(data, dtype, shape):
    """A scattered array on a worker: a fresh, aligned copy (Dask's frames put an array's
    data at any byte offset, and NumPy's loops over unaligned data run at half speed)."""
    out = np.empty(shape, dtype)
    out.reshape(-1).view(np.uint8)[:] = np.frombuffer(data, np.uint8)
    return out


class AlignedArray:
    """An array to scatter: it arrives as restore_array's aligned copy."""

    def __init__(self, array):
        self.array = np.ascontiguousarray(array)

    def __reduce__(self):
        return restore_array, (self.array.reshape(-1).view(np.uint8).data, self.array.dtype.str, self.array.shape)


def dumps_work(work, share):
    """(bytes, tokens of the arrays it refers to)."""
    buf = io.BytesIO()
    p = WorkPickler(buf, share)
    p.dump(work)
    return buf.getvalue(), sorted(p.tokens)


def loads_work(blob, shared):
    """The work from dumps_work's bytes, on a worker, with its shared arrays {token: array}."""
    _local.shared = shared
    try:
        return pickle.loads(blob)
    finally:
        _local.shared = None


def dumps_result(result):
    """A worker's result, by the installed names (they are the worker's own)."""
    return cloudpickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL)


class _Unpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if PREFIX and (module == "core" or module.startswith("core.")):
            module = PREFIX + module
        return super().find_class(module, name)


def loads_result(data):
    """A worker's result on the caller, its core names turned back into the caller's."""
    return _Unpickler(io.BytesIO(data)).load()
