"""Shape summaries of a segment: principal axes and oriented bounding boxes."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

from affordgrasp.errors import InputError


@dataclass(frozen=True)
class PrincipalAxes:
    """Principal component analysis of a point set.

    Attributes:
        mean: Centroid, shape (3,), m.
        axes: (3, 3) rotation whose columns are the principal directions by descending
            variance; each of the first two columns has its largest component positive and the
            third is their cross product (right-handed).
        variances: Variance along each column of ``axes``, shape (3,), descending, m².
    """

    mean: NDArray[np.float64]
    axes: NDArray[np.float64]
    variances: NDArray[np.float64]


@dataclass(frozen=True)
class OrientedBox:
    """A box around a point set.

    Attributes:
        center: Centre of the box, shape (3,), m.
        R: (3, 3) rotation whose columns are the box axes, sorted by ``extent`` descending.
        extent: Full edge length along each column of ``R``, shape (3,), descending, m.
    """

    center: NDArray[np.float64]
    R: NDArray[np.float64]
    extent: NDArray[np.float64]

    def to_local(self, points: ArrayLike) -> NDArray[np.float64]:
        """Points (N, 3) in the box's own frame (origin at the centre, axes = columns of R)."""
        out: NDArray[np.float64] = (np.asarray(points, np.float64) - self.center) @ self.R
        return out

    def contains(self, points: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """(N,) mask of points inside the box grown by ``margin`` m on every side."""
        half = self.extent / 2 + margin
        mask: NDArray[np.bool_] = np.all(np.abs(self.to_local(points)) <= half, axis=-1)
        return mask

    def corners(self) -> NDArray[np.float64]:
        """(8, 3) corners, m, in the frame the points were given in."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        out: NDArray[np.float64] = self.center + (signs * self.extent / 2) @ self.R.T
        return out

    @property
    def volume(self) -> float:
        """Volume, m³."""
        return float(np.prod(self.extent))


def _as_points(points: ArrayLike, what: str) -> NDArray[np.float64]:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{what} needs points of shape (N, 3), got {p.shape}")
    if len(p) == 0:
        raise InputError(f"{what} needs at least one point, got none")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{what} needs finite points; {int((~np.isfinite(p)).sum())} are not")
    return p


def _canonical_sign(axes: NDArray[np.float64]) -> NDArray[np.float64]:
    """Columns 0, 1 with their largest component positive, column 2 = column 0 × column 1."""
    out = axes.copy()
    for i in range(2):
        if out[np.argmax(np.abs(out[:, i])), i] < 0:
            out[:, i] = -out[:, i]
    a, b = out[:, 0], out[:, 1]
    out[:, 2] = (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    return out


def pca(points: ArrayLike) -> PrincipalAxes:
    """Principal axes of a point set.

    Args:
        points: Shape (N, 3), N >= 1, m.

    Returns:
        Mean, axes by descending variance and the (population) variances in m².
    """
    p = _as_points(points, "pca")
    mean = p.mean(axis=0)
    d = p - mean
    cov = d.T @ d / len(p)
    w, v = np.linalg.eigh(cov)
    order = np.argsort(w)[::-1]
    return PrincipalAxes(mean, _canonical_sign(v[:, order]), np.clip(w[order], 0.0, None))


def principal_axes_of_sets(point_sets: Sequence[NDArray[np.float64]]) -> list[PrincipalAxes]:
    """:func:`pca` of many point sets (each (N_k, 3), N_k >= 1) at once: one stacked
    eigen-decomposition instead of one per set."""
    if not point_sets:
        return []
    sizes = np.array([len(p) for p in point_sets])
    P = np.concatenate(point_sets)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    means = np.add.reduceat(P, starts, axis=0) / sizes[:, None]
    d = P - np.repeat(means, sizes, axis=0)
    outer = (d[:, :, None] * d[:, None, :]).reshape(len(P), 9)
    cov = (np.add.reduceat(outer, starts, axis=0) / sizes[:, None]).reshape(-1, 3, 3)
    w, v = np.linalg.eigh(cov)
    order = np.argsort(w, axis=1)[:, ::-1]
    axes = np.take_along_axis(v, order[:, None, :], axis=2)
    w = np.take_along_axis(w, order, axis=1)
    return [
        PrincipalAxes(means[k], _canonical_sign(axes[k]), np.clip(w[k], 0.0, None))
        for k in range(len(point_sets))
    ]


def _sorted_box(
    center: NDArray[np.float64], axes: NDArray[np.float64], extent: NDArray[np.float64]
) -> OrientedBox:
    order = np.argsort(-extent, kind="stable")
    return OrientedBox(center, _canonical_sign(axes[:, order]), extent[order])


def _min_area_rectangle(xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit direction (2,) of one side of the minimum-area rectangle around points (N, 2).

    Rotating calipers: one side of the minimum-area rectangle lies on an edge of the convex
    hull, so only the hull's edge directions need to be tried.
    """
    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        # Fewer than three points or all on one line: the rectangle is the segment itself.
        d = xy - xy.mean(axis=0)
        _, _, vt = np.linalg.svd(d, full_matrices=False)
        u = vt[0] if np.linalg.norm(d) > 0 else np.array([1.0, 0.0])
        return u / np.linalg.norm(u)
    edges = np.concatenate([hull[1:], hull[:1]]) - hull
    lengths = np.linalg.norm(edges, axis=1)
    dirs = edges[lengths > 0] / lengths[lengths > 0, None]
    normals = np.stack([-dirs[:, 1], dirs[:, 0]], axis=1)
    proj_u = hull @ dirs.T  # (hull vertices, candidate directions)
    proj_v = hull @ normals.T
    area = (proj_u.max(axis=0) - proj_u.min(axis=0)) * (proj_v.max(axis=0) - proj_v.min(axis=0))
    # Among (numerically) equal areas take the direction with the smallest angle in [0, pi/2),
    # so the answer does not depend on where qhull starts the hull.
    best = np.flatnonzero(area <= area.min() * (1 + 1e-9) + 1e-18)
    angles = np.mod(np.arctan2(dirs[best, 1], dirs[best, 0]), np.pi / 2)
    k = best[np.argmin(angles)]
    return dirs[k]


def oriented_bounding_box(points: ArrayLike) -> OrientedBox:
    """The OOBB of a segment seen from above: minimum-area rectangle in x-y, plus the z range.

    This is the one the extractors use. Objects in a box rest on the floor or on each other
    and the camera sees mostly their tops, so their visible points are far better described
    by a footprint and a height than by a free 3D box: the PCA box of a half-visible pipe tilts
    with the visible side and swaps axes with noise, while the minimum-area footprint (rotating
    calipers on the convex hull of the points projected on the horizontal plane) is stable and
    tight. :func:`oriented_bounding_box_pca` gives the free 3D box for comparison.

    Args:
        points: Shape (N, 3), N >= 1, m, a frame with z up (robot frame).

    Returns:
        A box with two horizontal axes and the vertical axis, sorted by extent descending.
    """
    p = _as_points(points, "oriented_bounding_box")
    xy = p[:, :2]
    u = _min_area_rectangle(xy)
    v = np.array([-u[1], u[0]])
    pu, pv = xy @ u, xy @ v
    lo = np.array([pu.min(), pv.min(), p[:, 2].min()])
    hi = np.array([pu.max(), pv.max(), p[:, 2].max()])
    mid = (lo + hi) / 2
    axes = np.array([[u[0], v[0], 0.0], [u[1], v[1], 0.0], [0.0, 0.0, 1.0]])
    center = np.array([*(mid[0] * u + mid[1] * v), mid[2]])
    return _sorted_box(center, axes, hi - lo)


def oriented_bounding_box_pca(points: ArrayLike) -> OrientedBox:
    """A free 3D box along the principal axes of the points (not the minimum-volume box).

    Args:
        points: Shape (N, 3), N >= 1, m, any frame.

    Returns:
        A box whose axes are the principal axes, sorted by extent descending.
    """
    p = _as_points(points, "oriented_bounding_box_pca")
    axes = pca(p).axes
    local = p @ axes
    lo, hi = local.min(axis=0), local.max(axis=0)
    return _sorted_box(axes @ ((lo + hi) / 2), axes, hi - lo)


def oriented_bounding_boxes(point_sets: Sequence[NDArray[np.float64]]) -> list[OrientedBox]:
    """:func:`oriented_bounding_box` of many point sets at once: the same boxes.

    Each set still needs its own convex hull, but the rotating calipers of all hulls (every
    hull edge direction against every vertex of its hull) are evaluated in one batch of array
    operations: this runs for every segment of every frame.

    Args:
        point_sets: Arrays of shape (N_k, 3), N_k >= 1, m, z up.
    """
    out: list[OrientedBox | None] = [None] * len(point_sets)
    hulls: list[NDArray[np.float64]] = []
    owners: list[int] = []
    for k, p in enumerate(point_sets):
        xy = p[:, :2]
        try:
            hv = xy[ConvexHull(xy).vertices]
        except (QhullError, ValueError):
            out[k] = oriented_bounding_box(p)  # degenerate sets: the single-set path decides
            continue
        hulls.append(hv)
        owners.append(k)
    if hulls:
        sizes = np.array([len(h) for h in hulls])
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        H = np.concatenate(hulls)
        group = np.repeat(np.arange(len(hulls)), sizes)
        nxt = np.arange(len(H)) + 1
        nxt[starts + sizes - 1] = starts  # wrap each hull's last vertex to its first
        edges = H[nxt] - H
        lengths = np.hypot(edges[:, 0], edges[:, 1])
        ok = lengths > 0
        dirs = edges / np.where(ok, lengths, 1.0)[:, None]
        # All (direction, vertex) pairs within each hull, direction-major: blocks of len(hull).
        per_dir = sizes[group]
        d_idx = np.repeat(np.arange(len(H)), per_dir)
        block_start = np.concatenate([[0], np.cumsum(per_dir)[:-1]])
        v_idx = starts[group][d_idx] + (np.arange(len(d_idx)) - np.repeat(block_start, per_dir))
        pu = np.einsum("ij,ij->i", H[v_idx], dirs[d_idx])
        nrm = np.stack([-dirs[:, 1], dirs[:, 0]], axis=1)
        pv = np.einsum("ij,ij->i", H[v_idx], nrm[d_idx])
        area = (np.maximum.reduceat(pu, block_start) - np.minimum.reduceat(pu, block_start)) * (
            np.maximum.reduceat(pv, block_start) - np.minimum.reduceat(pv, block_start)
        )
        area = np.where(ok, area, np.inf)
        gmin = np.minimum.reduceat(area, starts)
        tie = area <= gmin[group] * (1 + 1e-9) + 1e-18
        angle = np.where(tie, np.mod(np.arctan2(dirs[:, 1], dirs[:, 0]), np.pi / 2), np.inf)
        order = np.lexsort((np.arange(len(H)), angle, group))
        first = order[np.searchsorted(group[order], np.arange(len(hulls)))]
        # Every set's extent along its chosen u, v and z, in one pass over all points.
        U = dirs[first]
        V = np.stack([-U[:, 1], U[:, 0]], axis=1)
        P = np.concatenate([point_sets[k] for k in owners])
        n_pts = np.array([len(point_sets[k]) for k in owners])
        p_starts = np.concatenate([[0], np.cumsum(n_pts)[:-1]])
        owner_of = np.repeat(np.arange(len(owners)), n_pts)
        local = np.stack(
            [
                P[:, 0] * U[owner_of, 0] + P[:, 1] * U[owner_of, 1],
                P[:, 0] * V[owner_of, 0] + P[:, 1] * V[owner_of, 1],
                P[:, 2],
            ],
            axis=1,
        )
        lo = np.minimum.reduceat(local, p_starts, axis=0)
        hi = np.maximum.reduceat(local, p_starts, axis=0)
        mid = (lo + hi) / 2
        for j, k in enumerate(owners):
            u, v = U[j], V[j]
            axes = np.array([[u[0], v[0], 0.0], [u[1], v[1], 0.0], [0.0, 0.0, 1.0]])
            center = np.array([*(mid[j, 0] * u + mid[j, 1] * v), mid[j, 2]])
            out[k] = _sorted_box(center, axes, hi[j] - lo[j])
    return [b for b in out if b is not None]
