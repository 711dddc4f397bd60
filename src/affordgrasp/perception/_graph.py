from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from affordgrasp.errors import InputError
from affordgrasp.perception import _kernels


@dataclass(frozen=True)
class RadiusGraph:
    """Every pair of points closer than ``radius``: the one neighbour structure of step I.

    Built once per cloud from one kd-tree; outlier removal, normals, Euclidean clustering and
    region growing all read it, so no stage queries the tree again.

    Attributes:
        n: Number of points (nodes).
        radius: Pair distance bound, m.
        i: (E,) intp first point of each pair, sorted ascending.
        j: (E,) intp second point of each pair (``i < j``; each pair appears once).
    """

    n: int
    radius: float
    i: NDArray[np.intp]
    j: NDArray[np.intp]

    @classmethod
    def build(cls, points: NDArray[np.floating], radius: float) -> RadiusGraph:
        """All pairs of ``points`` (N, 3) within ``radius`` m.

        A grid of ``radius`` cells finds them (compiled); a cloud too wide for that grid goes
        through a kd-tree. Both give the same pairs.
        """
        n = len(points)
        if n < 2:
            empty = np.zeros(0, dtype=np.intp)
            return cls(n, float(radius), empty, empty)
        p = np.ascontiguousarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or not np.isfinite(p).all():
            raise InputError(f"RadiusGraph needs finite (N, 3) points, got shape {p.shape}")
        if not (np.isfinite(radius) and radius > 0):
            raise InputError(f"RadiusGraph radius must be a positive distance in m, got {radius}")
        shape = _kernels.grid_shape(p, radius)
        if float(shape[0]) * shape[1] * shape[2] <= _kernels.MAX_GRID_CELLS:
            i, j = _kernels.radius_pairs(p, float(radius), shape)
            return cls(n, float(radius), i.astype(np.intp), j.astype(np.intp))
        return cls.build_kdtree(p, radius)

    @classmethod
    def build_kdtree(cls, points: NDArray[np.floating], radius: float) -> RadiusGraph:
        """:meth:`build` through SciPy's kd-tree, for any extent."""
        n = len(points)
        if n < 2:
            empty = np.zeros(0, dtype=np.intp)
            return cls(n, float(radius), empty, empty)
        tree = cKDTree(points, balanced_tree=False, compact_nodes=False)
        pairs = tree.query_pairs(radius, output_type="ndarray").astype(np.int64, copy=False)
        if n < 2**31:  # sorting one packed key is several times faster than argsort and gather
            key = np.sort((pairs[:, 0] << 32) | pairs[:, 1])
            i, j = key >> 32, key & 0xFFFFFFFF
        else:
            order = np.argsort(pairs[:, 0])
            i, j = pairs[order, 0], pairs[order, 1]
        return cls(n, float(radius), i.astype(np.intp), j.astype(np.intp))

    @cached_property
    def _indptr(self) -> NDArray[np.intp]:
        return self._row_pointers(self.i)

    def _row_pointers(self, rows: NDArray[np.intp]) -> NDArray[np.intp]:
        indptr = np.zeros(self.n + 1, dtype=np.intp)
        np.cumsum(np.bincount(rows, minlength=self.n), out=indptr[1:])
        return indptr

    def degree(self) -> NDArray[np.int64]:
        """(N,) number of neighbours of each point (the point itself not counted)."""
        deg: NDArray[np.int64] = np.bincount(self.i, minlength=self.n) + np.bincount(
            self.j, minlength=self.n
        )
        return deg

    def subgraph(self, keep: NDArray[np.bool_]) -> RadiusGraph:
        """The graph on the points where ``keep`` (N,) is true, renumbered in order."""
        new_index = np.cumsum(keep) - 1
        e = keep[self.i] & keep[self.j]  # renumbering keeps the row order
        return RadiusGraph(int(keep.sum()), self.radius, new_index[self.i[e]], new_index[self.j[e]])

    @cached_property
    def _adjacency(self) -> csr_matrix:
        return csr_matrix((np.ones(len(self.j)), self.j, self._indptr), shape=(self.n, self.n))

    def adjacency(self, edges: NDArray[np.bool_] | None = None) -> csr_matrix:
        """(N, N) sparse matrix with a 1 per pair (upper triangle), optionally only ``edges``.

        The matrix of all pairs is built once and shared: do not modify it.
        """
        if edges is None:
            return self._adjacency
        i, j = self.i[edges], self.j[edges]
        return csr_matrix((np.ones(len(j)), j, self._row_pointers(i)), shape=(self.n, self.n))

    def neighbourhood_sum(self, values: NDArray[np.float64], rings: int) -> NDArray[np.float64]:
        """Sum of ``values`` (N, C) over each point's ``rings``-ring (itself included).

        With more than one ring, points are weighted by the number of paths that reach them,
        which gives a smooth kernel of radius about ``rings * radius``.
        """
        v = np.ascontiguousarray(values, dtype=np.float64)
        out: NDArray[np.float64] = _kernels.ring_sums(v, self.i, self.j, int(rings))
        return out

    def components(self, edges: NDArray[np.bool_] | None = None) -> NDArray[np.int64]:
        """(N,) connected-component label of each point over all (or the given) edges,
        numbered in the order of each component's first point."""
        use = np.ones(len(self.i), dtype=bool) if edges is None else np.asarray(edges, bool)
        lab: NDArray[np.int64] = _kernels.components(self.n, self.i, self.j, use)
        return lab
