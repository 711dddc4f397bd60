"""Shape summaries of a segment: principal axes and oriented bounding boxes."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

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


def _canonical_signs(axes: NDArray[np.float64]) -> NDArray[np.float64]:
    """Axes (S, 3, 3) with columns 0, 1 turned so their largest component is positive and
    column 2 = column 0 × column 1 (right-handed), for S rotations at once."""
    out = axes.copy()
    rows = np.arange(len(out))
    for i in range(2):
        col = out[:, :, i]
        flip = col[rows, np.argmax(np.abs(col), axis=1)] < 0
        out[flip, :, i] *= -1.0
    a, b = out[:, :, 0], out[:, :, 1]
    out[:, :, 2] = np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )
    return out


def _canonical_sign(axes: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`_canonical_signs` of one (3, 3) rotation."""
    out: NDArray[np.float64] = _canonical_signs(axes[None])[0]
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
    sizes = np.array([len(p) for p in point_sets], dtype=np.intp)
    means, axes, variances = _principal_axes(np.concatenate(point_sets), sizes)
    return [PrincipalAxes(means[k], axes[k], variances[k]) for k in range(len(sizes))]


def _principal_axes(
    points: NDArray[np.float64], sizes: NDArray[np.intp]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`pca` of many sets as arrays.

    Args:
        points: (N, 3) points of all sets, one set after the other, m.
        sizes: (S,) number of points of each set, each >= 1.

    Returns:
        ``(means, axes, variances)``: (S, 3) centroids, m; (S, 3, 3) principal directions as
        columns, by descending variance, signs as :func:`pca`; (S, 3) variances, m².
    """
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    means = np.add.reduceat(points, starts, axis=0) / sizes[:, None]
    d = points - np.repeat(means, sizes, axis=0)
    outer = (d[:, :, None] * d[:, None, :]).reshape(len(points), 9)
    cov = (np.add.reduceat(outer, starts, axis=0) / sizes[:, None]).reshape(-1, 3, 3)
    w, v = np.linalg.eigh(cov)
    order = np.argsort(w, axis=1)[:, ::-1]
    axes = _canonical_signs(np.take_along_axis(v, order[:, None, :], axis=2))
    return means, axes, np.clip(np.take_along_axis(w, order, axis=1), 0.0, None)


def _sorted_box(
    center: NDArray[np.float64], axes: NDArray[np.float64], extent: NDArray[np.float64]
) -> OrientedBox:
    order = np.argsort(-extent, kind="stable")
    return OrientedBox(center, _canonical_sign(axes[:, order]), extent[order])


# Directions 45° apart, counterclockwise: the polygon of a set's extreme points along them
# encloses most of its points, none of which can be a hull vertex. Their lengths do not matter.
_FAN = np.array(
    [[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1]], dtype=np.float64
)


def _hull_candidates(
    xy: NDArray[np.float64], starts: NDArray[np.intp], sizes: NDArray[np.intp]
) -> NDArray[np.intp]:
    """Indices of the points that may be convex hull vertices of their set (Akl-Toussaint).

    A point strictly inside the polygon of its set's extreme points along ``_FAN`` is no
    vertex; on a segment's footprint that is most points.

    Args:
        xy: (N, 2) points of all sets, one set after the other, m.
        starts: (S,) index of each set's first point.
        sizes: (S,) number of points of each set, each >= 1.
    """
    proj = xy @ _FAN.T  # (N, F)
    is_max = proj == np.repeat(np.maximum.reduceat(proj, starts, axis=0), sizes, axis=0)
    extreme = np.maximum.reduceat(np.where(is_max, np.arange(len(xy))[:, None], -1), starts, axis=0)
    corner = xy[extreme]  # (S, F, 2), counterclockwise
    edge = np.roll(corner, -1, axis=1) - corner
    inward_x, inward_y = -edge[..., 1], edge[..., 0]  # (S, F)
    offset = inward_x * corner[..., 0] + inward_y * corner[..., 1]
    offset[(edge == 0).all(axis=-1)] = -np.inf  # a repeated corner bounds nothing
    inside: NDArray[np.bool_] = np.all(
        xy[:, :1] * np.repeat(inward_x, sizes, axis=0)
        + xy[:, 1:] * np.repeat(inward_y, sizes, axis=0)
        > np.repeat(offset, sizes, axis=0),
        axis=1,
    )
    inside[extreme.ravel()] = False  # the corners themselves stay, whatever the rounding
    return np.flatnonzero(~inside)


def _convex_hulls(
    xy: NDArray[np.float64], sizes: NDArray[np.intp]
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Convex hull vertices of many 2D point sets at once.

    Andrew's monotone chain, with its sequential stack scan replaced by rounds that drop, in
    every chain at once, each point that does not turn the right way between its current
    neighbours (which stay): such a point lies on or inside a chord between two points of its
    set, so it is no vertex, and once no point drops every chain is convex, i.e. the hull.
    Points that :func:`_hull_candidates` rules out never enter the chains, which leaves a few
    rounds.

    Args:
        xy: (N, 2) points of all sets, one set after the other, m.
        sizes: (S,) number of points of each set, each >= 1.

    Returns:
        ``(vertices, counts)``: indices into ``xy`` of every set's hull vertices,
        counterclockwise from its lowest-x point, set after set; and (S,) their number per set
        (1 for a set of coincident points, 2 for collinear points). Collinear and repeated
        points are no vertices.
    """
    n_sets = len(sizes)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
    owner = np.repeat(np.arange(n_sets), sizes)
    cand = _hull_candidates(xy, starts, sizes)
    chain = cand[np.lexsort((xy[cand, 1], xy[cand, 0], owner[cand]))]
    # Repeated points are no vertices; dropping them here saves rounds.
    p, o = xy[chain], owner[chain]
    chain = chain[np.r_[True, (o[1:] != o[:-1]) | (p[1:] != p[:-1]).any(axis=1)]]
    # Every set's lower chain (keeps left turns), then every set's upper chain (right turns).
    idx = np.concatenate([chain, chain])
    which = np.concatenate([owner[chain], owner[chain] + n_sets])
    turn = np.repeat([1.0, -1.0], len(chain))
    # A chain's end points are vertices, so its inner points' neighbours never leave it.
    fixed = np.r_[True, which[1:] != which[:-1]] | np.r_[which[1:] != which[:-1], True]
    while True:
        p = xy[idx]
        a, b, c = p[:-2], p[1:-1], p[2:]
        cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (
            c[:, 0] - a[:, 0]
        )
        bad = np.zeros(len(idx), dtype=bool)
        bad[1:-1] = turn[1:-1] * cross <= 0
        bad &= ~fixed
        if not bad.any():
            break
        # Of neighbouring bad points only every other one goes, so that every dropped point
        # was judged against two that stay: with rounding, two neighbours that each look on
        # the chord of their neighbours may together be a vertex (nearly repeated points).
        pos = np.arange(len(idx))
        run = pos - np.maximum.accumulate(np.where(bad, 0, pos))  # 1, 2, ... along a bad run
        keep = ~bad | (run % 2 == 0)
        idx, which, turn, fixed = idx[keep], which[keep], turn[keep], fixed[keep]
    # Lower chain forwards, then the upper one backwards without the two shared end points.
    new = np.r_[True, which[1:] != which[:-1]]
    end = np.r_[which[1:] != which[:-1], True]
    upper = which >= n_sets
    stay = ~(upper & (new | end))
    pos = np.arange(len(idx))
    n = len(idx)
    key = (which % n_sets) * (2 * n) + np.where(upper, 2 * n - 1 - pos, pos)
    vertices = idx[stay][np.argsort(key[stay])]
    counts = np.bincount(owner[vertices], minlength=n_sets).astype(np.intp)
    return vertices, counts


def _line_direction(xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit direction (2,) of points (N, 2) that span no area: their principal axis."""
    d = xy - xy.mean(axis=0)
    if not np.any(d):
        return np.array([1.0, 0.0])
    u: NDArray[np.float64] = np.linalg.svd(d, full_matrices=False)[2][0]
    return u / np.linalg.norm(u)


def _min_area_directions(xy: NDArray[np.float64], sizes: NDArray[np.intp]) -> NDArray[np.float64]:
    """(S, 2) unit direction of one side of the minimum-area rectangle around each 2D set.

    Rotating calipers: one side of the minimum-area rectangle lies on an edge of the convex
    hull, so only the hull's edge directions need to be tried; all hulls' edge directions are
    tried against all their vertices in one batch. Among (numerically) equal areas the
    direction with the smallest angle in [0, pi/2) wins, so the answer does not depend on where
    the hull starts. Sets that span no area take their principal axis.

    Args:
        xy: (N, 2) points of all sets, one set after the other, m.
        sizes: (S,) number of points of each set, each >= 1.
    """
    vertices, counts = _convex_hulls(xy, sizes)
    out = np.empty((len(sizes), 2))
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    flat = counts < 3
    for k in np.flatnonzero(flat):
        out[k] = _line_direction(xy[starts[k] : starts[k] + sizes[k]])
    if flat.all():
        return out
    hsizes = counts[~flat]
    H = xy[vertices[np.repeat(~flat, counts)]]
    hstarts = np.concatenate([[0], np.cumsum(hsizes)[:-1]])
    group = np.repeat(np.arange(len(hsizes)), hsizes)
    nxt = np.arange(len(H)) + 1
    nxt[hstarts + hsizes - 1] = hstarts  # wrap each hull's last vertex to its first
    edges = H[nxt] - H
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    ok = lengths > 0
    dirs = edges / np.where(ok, lengths, 1.0)[:, None]
    # All (direction, vertex) pairs within each hull, direction-major: blocks of len(hull).
    per_dir = hsizes[group]
    d_idx = np.repeat(np.arange(len(H)), per_dir)
    block_start = np.concatenate([[0], np.cumsum(per_dir)[:-1]])
    v_idx = hstarts[group][d_idx] + (np.arange(len(d_idx)) - np.repeat(block_start, per_dir))
    pu = np.einsum("ij,ij->i", H[v_idx], dirs[d_idx])
    nrm = np.stack([-dirs[:, 1], dirs[:, 0]], axis=1)
    pv = np.einsum("ij,ij->i", H[v_idx], nrm[d_idx])
    area = (np.maximum.reduceat(pu, block_start) - np.minimum.reduceat(pu, block_start)) * (
        np.maximum.reduceat(pv, block_start) - np.minimum.reduceat(pv, block_start)
    )
    area = np.where(ok, area, np.inf)
    gmin = np.minimum.reduceat(area, hstarts)
    tie = area <= gmin[group] * (1 + 1e-9) + 1e-18
    angle = np.where(tie, np.mod(np.arctan2(dirs[:, 1], dirs[:, 0]), np.pi / 2), np.inf)
    order = np.lexsort((np.arange(len(H)), angle, group))
    out[~flat] = dirs[order[np.searchsorted(group[order], np.arange(len(hsizes)))]]
    return out


def _oriented_boxes(
    points: NDArray[np.float64], sizes: NDArray[np.intp]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`oriented_bounding_box` of many sets as arrays.

    Args:
        points: (N, 3) points of all sets, one set after the other, m, z up.
        sizes: (S,) number of points of each set, each >= 1.

    Returns:
        ``(center, R, extent)``: (S, 3) centres, m; (S, 3, 3) axes as columns, sorted by
        extent descending, with the signs of :func:`_canonical_sign`; (S, 3) full extents, m.
    """
    U = _min_area_directions(points[:, :2], sizes)
    V = np.stack([-U[:, 1], U[:, 0]], axis=1)
    owner = np.repeat(np.arange(len(sizes)), sizes)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    x, y = points[:, 0], points[:, 1]
    Uo, Vo = U[owner], V[owner]
    local = np.stack(
        [x * Uo[:, 0] + y * Uo[:, 1], x * Vo[:, 0] + y * Vo[:, 1], points[:, 2]], axis=1
    )
    lo = np.minimum.reduceat(local, starts, axis=0)
    hi = np.maximum.reduceat(local, starts, axis=0)
    mid = (lo + hi) / 2
    axes = np.zeros((len(sizes), 3, 3))
    axes[:, :2, 0], axes[:, :2, 1], axes[:, 2, 2] = U, V, 1.0
    center = np.column_stack([mid[:, :1] * U + mid[:, 1:2] * V, mid[:, 2]])
    extent = hi - lo
    order = np.argsort(-extent, axis=1, kind="stable")
    R = _canonical_signs(np.take_along_axis(axes, order[:, None, :], axis=2))
    return center, R, np.take_along_axis(extent, order, axis=1)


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
    center, R, extent = _oriented_boxes(p, np.array([len(p)], dtype=np.intp))
    return OrientedBox(center[0], R[0], extent[0])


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

    The convex hulls, rotating calipers and extents of all sets are computed together in one
    batch of array operations (no loop over the sets): this runs for every segment of every
    frame.

    Args:
        point_sets: Arrays of shape (N_k, 3), N_k >= 1, m, z up.
    """
    if not point_sets:
        return []
    sizes = np.array([len(p) for p in point_sets], dtype=np.intp)
    if sizes.min() == 0:
        raise InputError("oriented_bounding_boxes needs at least one point in every set")
    center, R, extent = _oriented_boxes(
        np.concatenate([np.asarray(p, dtype=np.float64) for p in point_sets]), sizes
    )
    return [OrientedBox(center[k], R[k], extent[k]) for k in range(len(sizes))]
