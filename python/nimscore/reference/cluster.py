"""One-dimensional single-linkage clustering, in plain NumPy."""

from __future__ import annotations

import numpy as np

__all__ = ["cluster_1d"]


def cluster_1d(values: np.ndarray, level: float) -> np.ndarray:
    """Flat single-linkage clusters of scalars cut at distance ``level``.

    On a line, single linkage at a cut ``level`` joins two neighbours (in
    sorted order) exactly when the gap between them is at most ``level``. So:
    sort, split wherever a gap exceeds ``level``, number the runs 1, 2, ... in
    ascending order of value. The partition equals
    ``fcluster(linkage(v[:, None], 'single'), level, 'distance')`` and the
    seed's ``HierarchicalClustering(...).getlevel(level)``.

    Returns
    -------
    numpy.ndarray of int64, shape (n,)
        The label of each value, in the input order.
    """
    v = np.asarray(values, dtype=np.float64)
    order = np.argsort(v, kind="stable")
    labels = np.zeros(len(v), dtype=np.int64)
    label = 0
    for rank, i in enumerate(order):
        if rank == 0 or v[i] - v[order[rank - 1]] > level:
            label += 1
        labels[i] = label
    return labels
