"""One grasp on a slice of an object: the part every extractor and the manual mode share."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances._config import ExtractorConfig
from affordgrasp.affordances._types import AffordanceSource, GraspAffordance, grasp_frame
from affordgrasp.errors import InputError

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
    n = float(np.linalg.norm(normal_up))
    if n < 1e-9:
        return _DOWN.copy()
    want = -normal_up / n
    angle = float(np.arccos(np.clip(want @ _DOWN, -1.0, 1.0)))
    if angle <= max_tilt_rad:
        return want
    side = want - (want @ _DOWN) * _DOWN
    side /= np.linalg.norm(side)
    return np.cos(max_tilt_rad) * _DOWN + np.sin(max_tilt_rad) * side


def _upward_normal(
    points: NDArray[np.float64], normals: NDArray[np.float64] | None
) -> NDArray[np.float64] | None:
    """Mean surface normal of a patch, pointing up; from the points' PCA without normals."""
    if normals is not None:
        n = normals * np.where(normals[:, 2:3] < 0, -1.0, 1.0)
        m = n.mean(axis=0)
        return m / np.linalg.norm(m) if np.linalg.norm(m) > 1e-9 else None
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
) -> GraspAffordance | None:
    """The grasp across one slice of an object's points, or None if the slice gives none.

    The slice holds the points within ``slice_width / 2`` of ``t_center`` along ``axis``. The
    fingers close along ``closing`` around the slice's whole extent (+ clearance); the centre
    sits midway across it, on the slice's top surface, pushed ``push_depth`` into the object.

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
    """
    t = points[:, :2] @ axis[:2]
    in_slice = np.abs(t - t_center) <= config.slice_width / 2
    if int(in_slice.sum()) < config.min_slice_points:
        return None
    sp = points[in_slice]
    sn = None if normals is None else normals[in_slice]
    q = sp[:, :2] @ closing[:2]
    lo, hi = float(q.min()), float(q.max())
    extent = hi - lo
    width = extent + config.clearance
    if enforce_opening and width > config.max_opening:
        return None
    q_mid = (lo + hi) / 2
    near = np.abs(q - q_mid) <= max(config.slice_width / 2, extent / 4)
    if int(near.sum()) < 3:
        near = np.zeros(len(sp), dtype=bool)
        near[np.argsort(np.abs(q - q_mid))[:3]] = True
    top_z = float(np.quantile(sp[near, 2], 0.9))
    normal_up = _upward_normal(sp[near], None if sn is None else sn[near])
    approach = tilted_approach(normal_up, np.deg2rad(config.max_tilt_deg))
    height = top_z - floor_z if floor_z is not None else np.inf
    depth = min(config.push_depth, max(height, 0.0) / 2)
    surface = np.array([*(t_center * axis[:2] + q_mid * closing[:2]), top_z])
    position = surface + depth * approach
    if np.min(np.linalg.norm(sp - position, axis=1)) > config.max_surface_distance:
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
