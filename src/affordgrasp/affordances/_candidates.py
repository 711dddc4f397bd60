"""One grasp on a slice of an object: the part every extractor and the manual mode share."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances._config import ExtractorConfig
from affordgrasp.affordances._types import (
    AffordanceSource,
    GraspAffordance,
    grasp_frame,
    grasp_poses,
)
from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3

_DOWN = np.array([0.0, 0.0, -1.0])


def left_of(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """``up × v`` for a horizontal ``v`` (3,): ``v`` turned 90° anticlockwise seen from above."""
    return np.array([-v[1], v[0], 0.0])


def right_of(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """``v × up`` for a horizontal ``v`` (3,): ``v`` turned 90° clockwise seen from above."""
    return np.array([v[1], -v[0], 0.0])


def horizontal_unit(v: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """``v`` projected on the horizontal plane and normalised, or None if nearly vertical."""
    h = np.array([v[0], v[1], 0.0])
    n = float(np.linalg.norm(h))
    return h / n if n > 1e-6 else None


def closing_from_principal_axes(
    first: NDArray[np.float64], second: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Horizontal unit closing direction orthogonal to the first principal component.

    This is the second component's horizontal projection whenever the first is horizontal.
    When the first tilts, its horizontal orthogonal stays across the object while the second's
    projection may turn along it, so the orthogonal is used; only a nearly vertical first
    component (horizontal part below 0.3) falls back to the second's projection.
    """
    h1 = np.array([first[0], first[1], 0.0])
    if np.linalg.norm(h1) >= 0.3:
        return left_of(h1 / np.linalg.norm(h1))
    h2 = horizontal_unit(second)
    return h2 if h2 is not None else np.array([1.0, 0.0, 0.0])


def check_segment(
    points_robot: NDArray[np.floating], normals: NDArray[np.floating] | None, what: str
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Points (M, 3) and normals (M, 3) as float64, or a clear InputError."""
    p = np.asarray(points_robot, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{what}: points must have shape (M, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{what}: points must be finite")
    if normals is None:
        return p, None
    n = np.asarray(normals, dtype=np.float64)
    if n.shape != p.shape:
        raise InputError(f"{what}: normals must match points {p.shape}, got {n.shape}")
    if not np.all(np.isfinite(n)):
        raise InputError(f"{what}: normals must be finite")
    return p, n


def tilted_approach(
    normal_up: NDArray[np.float64] | None, max_tilt_rad: float
) -> NDArray[np.float64]:
    """Approach (unit, from the palm into the object): against the normal, within the tilt limit."""
    if normal_up is None or max_tilt_rad <= 0:
        return _DOWN.copy()
    n = math.sqrt(float(normal_up @ normal_up))
    if n < 1e-9:
        return _DOWN.copy()
    want = -normal_up / n
    cos_angle = -float(want[2])  # want · down
    if cos_angle >= math.cos(max_tilt_rad):
        return want
    side = np.array([want[0], want[1], 0.0])
    side /= math.sqrt(float(side @ side))
    return math.cos(max_tilt_rad) * _DOWN + math.sin(max_tilt_rad) * side


def _upward_normal(
    points: NDArray[np.float64], normals: NDArray[np.float64] | None
) -> NDArray[np.float64] | None:
    """Mean surface normal of a patch, pointing up; from the points' PCA without normals."""
    if normals is not None:
        n = normals * np.where(normals[:, 2:3] < 0, -1.0, 1.0)
        m = n.mean(axis=0)
        norm = math.sqrt(float(m @ m))
        return m / norm if norm > 1e-9 else None
    if len(points) < 3:
        return None
    d = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    m = vt[-1]
    return -m if m[2] < 0 else m


def canonical_closing(closing: NDArray[np.float64]) -> NDArray[np.float64]:
    """The closing direction with the sign that makes x (or else y) positive."""
    k = 0 if abs(closing[0]) > 1e-9 else 1
    return -closing if closing[k] < 0 else closing


def grasp_in_slice(
    points: NDArray[np.float64],
    normals: NDArray[np.float64] | None,
    *,
    t_center: float,
    axis: NDArray[np.float64],
    closing: NDArray[np.float64],
    floor_z: float | None,
    config: ExtractorConfig,
    segment: int,
    source: AffordanceSource,
    n_segment_points: int,
    enforce_opening: bool = True,
    top_of_all: bool = False,
) -> GraspAffordance | None:
    """The grasp across one slice of an object's points, or None if the slice gives none.

    The slice holds the points within ``slice_width / 2`` of ``t_center`` along ``axis``. The
    fingers close along ``closing`` around the slice's whole extent (+ clearance); the centre
    sits midway across it, on the slice's top surface, pushed ``push_depth`` into the object.
    The top surface is that of the points near the middle of the extent, or with
    ``top_of_all`` of the whole slice (a grasp around a U profile: its middle is the floor
    between the walls the fingers close on), and the approach leans with that surface's
    normal (at most ``max_tilt_deg``), or with ``top_of_all`` comes straight down.

    Args:
        points: The object's points, shape (M, 3), m, robot frame.
        normals: Their unit normals (M, 3), or None to estimate the top's normal by PCA.
        t_center: Slice position along ``axis``, m.
        axis: Horizontal unit vector (3,) the slices are taken along.
        closing: Horizontal unit vector (3,) orthogonal to ``axis``.
        floor_z: Height of the box floor, m, or None if unknown.
        config: Candidate settings.
        segment: Label written into the affordance.
        source: Extractor name written into the affordance.
        n_segment_points: Size of the whole segment, for the score.
        enforce_opening: Drop the slice when its width exceeds the hand's opening.
        top_of_all: Take the top surface from every point of the slice, and approach
            straight down.
    """
    # Contiguous (M, 3) @ (3,) products: much faster than on the strided [:, :2] view.
    axis_h = np.array([axis[0], axis[1], 0.0])
    closing_h = np.array([closing[0], closing[1], 0.0])
    t = points @ axis_h
    in_slice = np.abs(t - t_center) <= config.slice_width / 2
    if int(in_slice.sum()) < config.min_slice_points:
        return None
    sp = points[in_slice]
    sn = None if normals is None else normals[in_slice]
    q = sp @ closing_h
    lo, hi = float(q.min()), float(q.max())
    extent = hi - lo
    width = extent + config.clearance
    if enforce_opening and width > config.max_opening:
        return None
    q_mid = (lo + hi) / 2
    near = np.abs(q - q_mid) <= max(config.slice_width / 2, extent / 4)
    if top_of_all:
        near = np.ones(len(sp), dtype=bool)
    if int(near.sum()) < 3:
        near = np.zeros(len(sp), dtype=bool)
        near[np.argsort(np.abs(q - q_mid))[:3]] = True
    z_near = sp[near, 2]
    k = int(0.9 * (len(z_near) - 1))
    top_z = float(np.partition(z_near, k)[k])  # ~90th percentile, without np.quantile's overhead
    normal_up = _upward_normal(sp[near], None if sn is None else sn[near])
    # Around a whole object the hand comes straight down: the walls' normals say nothing
    # about where it should lean.
    approach = (
        _DOWN.copy() if top_of_all else tilted_approach(normal_up, np.deg2rad(config.max_tilt_deg))
    )
    height = top_z - floor_z if floor_z is not None else np.inf
    depth = min(config.push_depth, max(height, 0.0) / 2)
    surface = np.array([*(t_center * axis[:2] + q_mid * closing[:2]), top_z])
    position = surface + depth * approach
    d = sp - position
    if float(np.min(np.einsum("ij,ij->i", d, d))) > config.max_surface_distance**2:
        return None

    fit = float(np.clip((config.max_opening - width) / (0.5 * config.max_opening), 0.0, 1.0))
    flat = float(np.clip(normal_up[2], 0.0, 1.0)) if normal_up is not None else 0.0
    size = min(1.0, n_segment_points / config.full_score_points)
    score = 0.4 * fit + 0.3 * flat + 0.3 * size
    return GraspAffordance(
        grasp_frame(position, approach, canonical_closing(closing)),
        width=width,
        segment=segment,
        source=source,
        score=score,
    )


def grasps_in_slices(
    points: NDArray[np.float64],
    normals: NDArray[np.float64] | None,
    *,
    t_centers: NDArray[np.float64],
    axis: NDArray[np.float64],
    closing: NDArray[np.float64],
    floor_z: float | None,
    config: ExtractorConfig,
    segment: int,
    source: AffordanceSource,
    n_segment_points: int,
) -> list[GraspAffordance]:
    """:func:`grasp_in_slice` for many slices of one segment at once, in order of ``t_centers``.

    The same grasps as calling :func:`grasp_in_slice` per centre, computed with one pass of
    grouped numpy reductions instead of ~30 small operations per slice: this runs on every
    segment of every frame. Overlapping slices (``slice_width`` > centre spacing), missing
    normals and slices with fewer than three points near their middle take the per-slice path.

    Args:
        t_centers: (K,) slice positions along ``axis``, m, increasing and evenly spaced.
        Others: as for :func:`grasp_in_slice`.
    """
    centers = np.asarray(t_centers, dtype=np.float64).reshape(-1)
    K = len(centers)

    def one(tc: float) -> GraspAffordance | None:
        return grasp_in_slice(
            points,
            normals,
            t_center=tc,
            axis=axis,
            closing=closing,
            floor_z=floor_z,
            config=config,
            segment=segment,
            source=source,
            n_segment_points=n_segment_points,
        )

    half = config.slice_width / 2
    spacing = float(centers[1] - centers[0]) if K > 1 else np.inf
    if K == 0:
        return []
    if normals is None or spacing < config.slice_width or len(points) == 0:
        return [g for g in (one(float(tc)) for tc in centers) if g is not None]

    axis_h = np.array([axis[0], axis[1], 0.0])
    closing_h = np.array([closing[0], closing[1], 0.0])
    t = points @ axis_h
    k_all = np.zeros(len(points), dtype=np.intp) if K == 1 else np.rint((t - centers[0]) / spacing)
    k_all = np.clip(k_all, 0, K - 1).astype(np.intp)
    idx = np.flatnonzero(np.abs(t - centers[k_all]) <= half)
    ks = k_all[idx]
    order = np.argsort(ks, kind="stable")
    idx, ks = idx[order], ks[order]
    found = grasps_in_groups(
        points[idx],
        normals[idx],
        ks,
        t_centers=centers,
        axes_h=np.tile(axis_h, (K, 1)),
        closings_h=np.tile(closing_h, (K, 1)),
        floor_z=floor_z,
        config=config,
        segments=np.full(K, segment),
        n_segment_points=np.full(K, n_segment_points),
        source=source,
    )
    out: list[GraspAffordance] = []
    for k, g in enumerate(found):
        if g is None and found.fallback[k]:
            g = one(float(centers[k]))
        if g is not None:
            out.append(g)
    return out


class GroupGrasps(list[GraspAffordance | None]):
    """One entry per group (None where a group gives no grasp); ``fallback[k]`` marks groups
    the grouped path could not decide (fewer than three points near the middle)."""

    fallback: NDArray[np.bool_]


@dataclass(frozen=True)
class SliceGraspArrays:
    """The grasps of K slices as arrays, from :func:`grasp_arrays_in_groups`.

    Attributes:
        valid: (K,) the slice gives a grasp.
        fallback: (K,) the grouped path could not decide the slice (fewer than three points near
            its middle): :func:`grasp_in_slice` on the whole segment decides it.
        poses: (K, 7) grasp poses as ``wxyz_xyz`` (quaternion, then position in m, robot
            frame); zero where not ``valid``.
        width: (K,) opening width, m.
        score: (K,) score in [0, 1].
    """

    valid: NDArray[np.bool_]
    fallback: NDArray[np.bool_]
    poses: NDArray[np.float64]
    width: NDArray[np.float64]
    score: NDArray[np.float64]

    def affordance(
        self, k: int, *, segment: int, source: AffordanceSource, id: int = -1
    ) -> GraspAffordance:
        """Slice ``k``'s grasp (``valid[k]`` must hold) as an affordance."""
        return GraspAffordance(
            SE3._from_valid(self.poses[k]),
            width=float(self.width[k]),
            segment=segment,
            source=source,
            score=float(self.score[k]),
            id=id,
        )


def grasps_in_groups(
    sp: NDArray[np.float64],
    sn: NDArray[np.float64],
    ks: NDArray[np.intp],
    *,
    t_centers: NDArray[np.float64],
    axes_h: NDArray[np.float64],
    closings_h: NDArray[np.float64],
    floor_z: float | None,
    config: ExtractorConfig,
    segments: NDArray[np.integer],
    n_segment_points: NDArray[np.integer],
    source: AffordanceSource,
) -> GroupGrasps:
    """The grasp of each of K slices at once, by grouped numpy reductions (see grasp_in_slice).

    Args:
        sp: (M, 3) points of all slices, m, robot frame, sorted by slice.
        sn: (M, 3) their unit normals.
        ks: (M,) slice index of each point, sorted ascending, in [0, K).
        t_centers: (K,) each slice's position along its axis, m.
        axes_h: (K, 3) each slice's horizontal unit axis.
        closings_h: (K, 3) each slice's horizontal unit closing direction.
        floor_z: Height of the box floor, m, or None.
        config: Candidate settings.
        segments: (K,) segment label of each slice.
        n_segment_points: (K,) size of each slice's segment.
        source: Extractor name written into the affordances.
    """
    found = grasp_arrays_in_groups(
        sp,
        sn,
        ks,
        t_centers=t_centers,
        axes_h=axes_h,
        closings_h=closings_h,
        floor_z=floor_z,
        config=config,
        n_segment_points=n_segment_points,
    )
    result = GroupGrasps(
        found.affordance(k, segment=int(segments[k]), source=source) if ok else None
        for k, ok in enumerate(found.valid.tolist())
    )
    result.fallback = found.fallback
    return result


def grasp_arrays_in_groups(
    sp: NDArray[np.float64],
    sn: NDArray[np.float64],
    ks: NDArray[np.intp],
    *,
    t_centers: NDArray[np.float64],
    axes_h: NDArray[np.float64],
    closings_h: NDArray[np.float64],
    floor_z: float | None,
    config: ExtractorConfig,
    n_segment_points: NDArray[np.integer],
) -> SliceGraspArrays:
    """:func:`grasps_in_groups` as arrays, without building an affordance per slice.

    Args: as for :func:`grasps_in_groups`.
    """
    K = len(t_centers)
    counts = np.bincount(ks, minlength=K)
    valid = counts >= config.min_slice_points
    if not valid.any():
        empty = np.zeros(K)
        return SliceGraspArrays(valid, valid.copy(), np.zeros((K, 7)), empty, empty)
    half = config.slice_width / 2
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    nonempty = counts > 0
    qs = np.einsum("ij,ij->i", sp, closings_h[ks])
    lo = np.zeros(K)  # empty slices stay 0 (they are not valid): no inf - inf below
    hi = np.zeros(K)
    lo[nonempty] = np.minimum.reduceat(qs, starts[nonempty])
    hi[nonempty] = np.maximum.reduceat(qs, starts[nonempty])
    extent = hi - lo
    width = extent + config.clearance
    valid &= width <= config.max_opening
    q_mid = (lo + hi) / 2
    thr = np.maximum(half, extent / 4)
    near = np.abs(qs - q_mid[ks]) <= thr[ks]
    kn = ks[near]
    near_count = np.bincount(kn, minlength=K)
    fallback = valid & (near_count < 3)
    valid &= ~fallback
    # ~90th percentile of the near points' heights per slice: sort by (slice, z), then index.
    zn = sp[near, 2]
    by_z = np.argsort(zn)
    # A stable sort on 16-bit keys is a radix sort: several times faster than lexsort.
    kn_key = kn[by_z].astype(np.int16 if K < 2**15 else np.int64)
    zsorted = zn[by_z[np.argsort(kn_key, kind="stable")]]
    nstarts = np.concatenate([[0], np.cumsum(near_count)[:-1]])
    has_near = near_count > 0
    top_z = np.zeros(K)
    top_z[has_near] = zsorted[nstarts[has_near] + (0.9 * (near_count[has_near] - 1)).astype(int)]
    # Mean upward normal of the near points per slice, then the tilt-limited approach.
    nn = sn[near]
    nn = nn * np.where(nn[:, 2:3] < 0, -1.0, 1.0)
    sums = np.zeros((K, 3))
    sums[has_near] = np.add.reduceat(nn, nstarts[has_near], axis=0)
    mean = sums / np.maximum(near_count, 1)[:, None]
    norm = np.linalg.norm(mean, axis=1)
    has_normal = norm > 1e-9
    up = np.where(has_normal[:, None], mean / np.where(has_normal, norm, 1.0)[:, None], 0.0)
    approach = np.tile(_DOWN, (K, 1))
    max_tilt = np.deg2rad(config.max_tilt_deg)
    if max_tilt > 0:
        want = -up
        within = has_normal & (-want[:, 2] >= np.cos(max_tilt))
        approach[within] = want[within]
        tilt = has_normal & ~within
        if tilt.any():
            side = np.column_stack([want[tilt, 0], want[tilt, 1], np.zeros(int(tilt.sum()))])
            side /= np.linalg.norm(side, axis=1, keepdims=True)
            approach[tilt] = np.cos(max_tilt) * _DOWN + np.sin(max_tilt) * side
    height = top_z - floor_z if floor_z is not None else np.full(K, np.inf)
    depth = np.minimum(config.push_depth, np.maximum(height, 0.0) / 2)
    position = t_centers[:, None] * axes_h + q_mid[:, None] * closings_h
    position[:, 2] = top_z
    position += depth[:, None] * approach
    d = sp - position[ks]
    d2 = np.einsum("ij,ij->i", d, d)
    dmin2 = np.full(K, np.inf)
    dmin2[nonempty] = np.minimum.reduceat(d2, starts[nonempty])
    valid &= dmin2 <= config.max_surface_distance**2

    fit = np.clip((config.max_opening - width) / (0.5 * config.max_opening), 0.0, 1.0)
    flat = np.where(has_normal, np.clip(up[:, 2], 0.0, 1.0), 0.0)
    size = np.minimum(1.0, n_segment_points / config.full_score_points)
    score = 0.4 * fit + 0.3 * flat + 0.3 * size
    ks_valid = np.flatnonzero(valid)
    poses = np.zeros((K, 7))
    if len(ks_valid):
        closing_c = closings_h[ks_valid].copy()
        # canonical_closing for all at once: the sign that makes x (or else y) positive.
        k_axis = np.where(np.abs(closing_c[:, 0]) > 1e-9, 0, 1)
        closing_c[closing_c[np.arange(len(ks_valid)), k_axis] < 0] *= -1
        poses[ks_valid] = grasp_poses(position[ks_valid], approach[ks_valid], closing_c)
    return SliceGraspArrays(valid, fallback, poses, width, score)
