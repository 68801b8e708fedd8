# ruff: noqa: RUF005 -- list concatenations kept as upstream wrote them
"""python-cluster's ``HierarchicalClustering`` as the thesis called it, ported.

The thesis does ``cl = cluster.HierarchicalClustering(ranges, lambda x,y:
abs(x-y))`` and ``clusters = cl.getlevel(5)`` (thesis l. 1643-1645), with the
``python-cluster`` package (Michel Albert, 2006; ``import cluster``, thesis
l. 1318). Its constructor's linkage defaults to ``'single'``. This is the
1.1-series algorithm, function for function (``genmatrix``,
``Cluster.fullyflatten``, ``Cluster.getlevel``,
``HierarchicalClustering.singleLinkageDistance`` / ``cluster`` /
``getlevel``), including its bookkeeping: after each merge the two merged
entries are dropped with ``list.remove(self._data[i])``, which removes the
*first entry equal* to that one. Plain numbers compare by value, so where the
data holds equal numbers the wrong copy can go, and a value is lost while
another is counted twice (reported upstream as exhuma/python-cluster issue 11,
"HierarchicalClustering Losing Values", 2013). ``remove_by_value=False``
drops the entries by position instead: the algorithm as its author meant it,
plain single linkage.

Python 2 to 3: ``cell < None`` was False in Python 2, so the first
off-diagonal cell started the minimum; the test is reordered to say so.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["Cluster", "HierarchicalClustering", "genmatrix"]


def genmatrix(
    items: list[Any], combinfunc: Callable[[Any, Any], Any], symmetric: bool, diagonal: Any
) -> list[list[Any]]:
    """python-cluster's ``genmatrix``: the matrix of ``combinfunc`` over all pairs."""
    matrix: list[list[Any]] = []
    row_index = 0
    for item in items:
        row = []
        col_index = 0
        for item2 in items:
            if diagonal is not None and col_index == row_index:
                row.append(diagonal)
            elif symmetric and col_index < row_index:
                row.append(matrix[col_index][row_index])
            else:
                row.append(combinfunc(item, item2))
            col_index += 1
        matrix.append(row)
        row_index += 1
    return matrix


class Cluster:
    """python-cluster's ``Cluster``: a level and two items (items or clusters).

    No ``__eq__``: clusters compare by identity, as old-style Python 2
    instances did, which is what ``list.remove`` relies on.
    """

    def __init__(self, level: Any, *args: Any) -> None:
        self._level = level
        self._items = list(args)
        self._flat: list[Any] | None = None

    def items(self) -> list[Any]:
        """The two merged items."""
        return self._items

    def fullyflatten(self, *args: Any) -> list[Any]:
        """All leaf items, left to right.

        A cluster's items never change once made, so the list is kept after
        the first call (the one departure from upstream, for speed only: the
        clustering is cubic in the number of values); callers get a copy.
        """
        if len(args) == 0:
            if self._flat is None:
                self._flat = self._flatten()
            return list(self._flat)
        return args[0].fullyflatten()

    def _flatten(self) -> list[Any]:
        flattened_items: list[Any] = []
        for item in self._items:
            if isinstance(item, Cluster):
                flattened_items = flattened_items + item.fullyflatten()
            else:
                flattened_items.append(item)
        return flattened_items

    def level(self) -> Any:
        """The distance at which the two items were merged."""
        return self._level

    def getlevel(self, threshold: Any) -> list[list[Any]]:
        """python-cluster's ``Cluster.getlevel``, branch for branch."""
        left = self._items[0]
        right = self._items[1]
        if self.level() <= threshold:
            return [self.fullyflatten()]
        if isinstance(left, Cluster) and left.level() <= threshold:
            if isinstance(right, Cluster):
                return [left.fullyflatten()] + right.getlevel(threshold)
            return [left.fullyflatten()] + [[right]]
        elif isinstance(right, Cluster) and right.level() <= threshold:
            if isinstance(left, Cluster):
                return left.getlevel(threshold) + [right.fullyflatten()]
            return [[left]] + [right.fullyflatten()]
        if isinstance(left, Cluster) and isinstance(right, Cluster):
            return left.getlevel(threshold) + right.getlevel(threshold)
        elif isinstance(left, Cluster):
            return left.getlevel(threshold) + [[right]]
        elif isinstance(right, Cluster):
            return [[left]] + right.getlevel(threshold)
        return [[left], [right]]


class HierarchicalClustering:
    """python-cluster's ``HierarchicalClustering`` with its default single linkage.

    Examples
    --------
    The upstream docstring's example (its partition; upstream printed
    another order), and the lost value of issue 11:

    >>> distance = lambda x, y: abs(x - y)
    >>> HierarchicalClustering([123, 334, 345, 242, 234, 1, 3], distance).getlevel(90)
    [[1, 3], [123], [242, 234], [334, 345]]
    >>> HierarchicalClustering([10, 30, 10, 35], distance).getlevel(10)
    [[35], [10, 10, 10]]
    >>> HierarchicalClustering([10, 30, 10, 35], distance, remove_by_value=False).getlevel(10)
    [[10, 10], [30, 35]]
    """

    def __init__(
        self,
        data: list[Any],
        distance_function: Callable[[Any, Any], Any],
        linkage: str = "single",
        *,
        remove_by_value: bool = True,
    ) -> None:
        if linkage != "single":
            raise NotImplementedError("only the default, single linkage, is ported")
        self.distance = distance_function
        self._input = data
        self._data = data[:]
        self.linkage = self.single_linkage_distance
        self.remove_by_value = remove_by_value
        self._cluster_created = False

    def single_linkage_distance(self, x: Any, y: Any) -> Any:
        """``singleLinkageDistance``: the shortest distance between members."""
        xs = x.fullyflatten() if isinstance(x, Cluster) else [x]
        ys = y.fullyflatten() if isinstance(y, Cluster) else [y]
        mindist = self.distance(xs[0], ys[0])
        for k in xs:
            for m in ys:
                mindist = min(mindist, self.distance(k, m))
        return mindist

    def cluster(self) -> None:
        """``cluster()``: merge the closest pair until one cluster is left."""
        matrix: list[list[Any]] = []
        while len(matrix) > 2 or matrix == []:
            matrix = genmatrix(self._data, self.linkage, True, 0)
            smallestpair = None
            mindistance = None
            rowindex = 0
            for row in matrix:
                cellindex = 0
                for cell in row:
                    if (rowindex != cellindex) and (smallestpair is None or cell < mindistance):
                        smallestpair = (rowindex, cellindex)
                        mindistance = cell
                    cellindex += 1
                rowindex += 1
            assert smallestpair is not None
            level = matrix[smallestpair[1]][smallestpair[0]]
            cluster = Cluster(level, self._data[smallestpair[0]], self._data[smallestpair[1]])
            hi, lo = max(smallestpair), min(smallestpair)
            if self.remove_by_value:
                self._data.remove(self._data[hi])
                self._data.remove(self._data[lo])
            else:
                del self._data[hi]
                del self._data[lo]
            self._data.append(cluster)
        self._cluster_created = True

    def getlevel(self, threshold: Any) -> list[Any]:
        """``getlevel``: the clusters no more than ``threshold`` apart inside.

        Fewer than two inputs come back as they are (the input list itself),
        as upstream.
        """
        if len(self._input) <= 1:
            return self._input
        if not self._cluster_created:
            self.cluster()
        return self._data[0].getlevel(threshold)
