"""Form factors that stay on the workers: each gather chunk's piece (a solve.CSR) is kept by
the worker that made it, and a product F @ x sends x to the workers (once per product) and
brings back each piece's rows. The caller holds no entry of F."""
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

    def __matmul__(self, x):
        from .session import ClusterError
        client = self.cluster.client
        if client.status != "running":
            raise ClusterError("the bake's form factors were held by a cluster that is closed or lost")
        xf = np.ascontiguousarray(np.asarray(x).T, dtype=np.float32)
        x_future = client.scatter(xf, broadcast=True, hash=False)
        parts = [client.submit(self.cluster.worker.product, p.future, x_future, pure=False) for p in self.pieces]
        y = np.zeros((self.n, xf.shape[0]))
        for rows, values in client.gather(parts):
            y[rows] += values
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
