"""Form factors that stay on the workers: each gather chunk's piece (a solve.CSR) is kept by
the worker that made it, and a product F @ x sends x to the workers (once per product) and
brings back each piece's rows. The caller holds no entry of F."""
import time

import numpy as np


class RemotePiece:
    """A piece of F on the cluster: its future and its entry count."""

    def __init__(self, cluster, future, nnz):
        self.cluster, self.future, self.nnz = cluster, future, nnz

    def __reduce__(self):
        raise TypeError("a form-factor piece held by the cluster cannot be pickled: it stays on its worker")


class RemoteCSR:
    """PiecesCSR's interface (n, nnz, @) over pieces held by the workers."""

    def __init__(self, pieces, n):
        self.pieces, self.n = pieces, n
        self.cluster = pieces[0].cluster
        self.nnz = sum(p.nnz for p in pieces)
        # the pieces each worker holds bundled there, so that a product is one task per
        # worker (a piece's own tasks cost the scheduler more than their sums)
        client = self.cluster.client
        where = client.who_has([p.future for p in pieces])
        groups = {}
        for p in pieces:
            holders = where.get(p.future.key) or ("",)
            groups.setdefault(sorted(holders)[0], []).append(p.future)
        self.bundles = [client.submit(self.cluster.worker.bundle, *futures, workers=[addr] if addr else None,
                                      allow_other_workers=True, pure=False) for addr, futures in groups.items()]

    def product(self, x, dtype=np.float64):
        """self @ x in dtype (the local matrix's PiecesCSR.product)."""
        return (self @ x).astype(dtype, copy=False)

    def __matmul__(self, x):
        from .session import REVIVALS, ClusterError
        client = self.cluster.client
        if client.status != "running":
            raise ClusterError("the bake's form factors were held by a cluster that is closed or lost")
        t0 = time.perf_counter()
        xf = np.ascontiguousarray(np.asarray(x).T, dtype=np.float32)
        y = np.zeros((self.n, xf.shape[0]))
        back = 0
        # x lives on one worker until the products fetch it: that worker's death loses it,
        # so a failed product sends x again (a lost bundle Dask makes again from its inputs)
        for attempt in range(REVIVALS + 1):
            x_future = self.cluster.scatter(xf)
            parts = [client.submit(self.cluster.worker.product, b, x_future, pure=False) for b in self.bundles]
            try:
                sums = client.gather(parts)
                break
            except Exception:
                if client.status != "running":
                    raise ClusterError("lost the Dask scheduler during the solve: nothing was written") from None
                if attempt == REVIVALS:
                    raise ClusterError("the workers holding the form factors were lost with the data they were "
                                       "made from (a cluster of one worker, or all of them at once): nothing was "
                                       "written; bake again") from None
        for rows, values in sums:
            y[rows] += values
            back += rows.nbytes + values.nbytes
        self.cluster.products.append(dict(seconds=time.perf_counter() - t0, sent_bytes=xf.nbytes, back_bytes=back,
                                          tasks=len(parts)))
        return y

    def __reduce__(self):
        raise TypeError("form factors held by the cluster cannot be pickled (save the bake without --cluster "
                        "to keep its transport)")


def pieces_matrix(pieces, n, threads):
    """The form factors of a gather's pieces: PiecesCSR for local pieces, RemoteCSR for pieces
    the cluster keeps."""
    if pieces and isinstance(pieces[0], RemotePiece):
        return RemoteCSR(pieces, n)
    from ..radiosity.solve import PiecesCSR
    return PiecesCSR(pieces, n, threads)
