"""Step II: the operator draws a line on the camera image; the points under it give one grasp."""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from affordgrasp.affordances._candidates import (
    closing_from_principal_axes,
    grasp_in_slice,
    right_of,
)
from affordgrasp.affordances._config import ExtractorConfig
from affordgrasp.affordances._geometry import pca
from affordgrasp.affordances._types import GraspAffordance
from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec
from affordgrasp.io import PointCloud
from affordgrasp.perception import Segmentation


def _check_line(line_uv: ArrayLike, line_width_px: float) -> NDArray[np.float64]:
    try:
        line = np.asarray(line_uv, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"line must be an array of (u, v) pixels, got {line_uv!r}") from None
    if line.ndim != 2 or line.shape[1] != 2:
        raise InputError(f"line must have shape (K, 2) as (u, v) pixels, got {line.shape}")
    if len(line) < 2:
        raise InputError(f"line needs at least 2 points, got {len(line)}")
    if not np.all(np.isfinite(line)):
        raise InputError("line has non-finite (NaN or inf) pixel coordinates")
    if float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum()) == 0:
        raise InputError("line has zero length: all its points are the same pixel")
    if not (isinstance(line_width_px, int | float) and math.isfinite(line_width_px)):
        raise InputError(f"line_width_px must be a finite number, got {line_width_px!r}")
    if line_width_px <= 0:
        raise InputError(f"line_width_px must be > 0 pixels, got {line_width_px}")
    return line


def points_under_line(
    cloud: PointCloud, line_uv: ArrayLike, *, line_width_px: float = 6.0
) -> NDArray[np.bool_]:
    """Which points of an organised cloud lie under a polyline drawn on its image.

    The polyline is rasterised with its width (every pixel within ``line_width_px / 2`` of a
    segment, round caps and joins), and a point is selected when its ``pixels`` entry falls on
    a rasterised pixel.

    Args:
        cloud: A cloud with ``pixels`` (any frame).
        line_uv: Polyline vertices, shape (K, 2), K >= 2, (u, v) pixels of the same image.
        line_width_px: Full width of the drawn line, pixels.

    Returns:
        (N,) bool mask into ``cloud``.
    """
    line = _check_line(line_uv, line_width_px)
    if cloud.pixels is None:
        raise InputError(
            "the cloud has no pixel coordinates, so a line on the image cannot select points; "
            "build it from a depth image (organised cloud)"
        )
    pix = cloud.pixels
    mask = np.zeros(len(cloud), dtype=bool)
    if len(pix) == 0:
        return mask
    r = line_width_px / 2
    # Raster only where both the line and the cloud's pixels are.
    lo = np.maximum(np.floor(line.min(axis=0) - r), pix.min(axis=0)).astype(np.int64)
    hi = np.minimum(np.ceil(line.max(axis=0) + r), pix.max(axis=0)).astype(np.int64)
    if np.any(hi < lo):
        return mask
    raster = np.zeros((hi[1] - lo[1] + 1, hi[0] - lo[0] + 1), dtype=bool)
    for a, b in itertools.pairwise(line):
        blo = np.maximum(np.floor(np.minimum(a, b) - r), lo).astype(np.int64)
        bhi = np.minimum(np.ceil(np.maximum(a, b) + r), hi).astype(np.int64)
        if np.any(bhi < blo):
            continue
        u, v = np.meshgrid(
            np.arange(blo[0], bhi[0] + 1), np.arange(blo[1], bhi[1] + 1), indexing="xy"
        )
        d = b - a
        length2 = float(d @ d)
        s = np.zeros(u.shape) if length2 == 0 else ((u - a[0]) * d[0] + (v - a[1]) * d[1]) / length2
        s = np.clip(s, 0.0, 1.0)
        dist2 = (u - a[0] - s * d[0]) ** 2 + (v - a[1] - s * d[1]) ** 2
        raster[blo[1] - lo[1] : bhi[1] - lo[1] + 1, blo[0] - lo[0] : bhi[0] - lo[0] + 1] |= (
            dist2 <= r * r
        )
    inside = np.all((pix >= lo) & (pix <= hi), axis=1)
    mask[inside] = raster[pix[inside, 1] - lo[1], pix[inside, 0] - lo[0]]
    return mask


def _run_around(q: NDArray[np.float64], q0: float, gap: float) -> NDArray[np.bool_]:
    """Mask of the values reachable from the one nearest ``q0`` in steps of at most ``gap``."""
    order = np.argsort(q)
    qs = q[order]
    start = int(np.argmin(np.abs(qs - q0)))
    breaks = np.flatnonzero(np.diff(qs) > gap)  # a break after index k splits k | k+1
    first = int(breaks[breaks < start].max()) + 1 if np.any(breaks < start) else 0
    last = int(breaks[breaks >= start].min()) if np.any(breaks >= start) else len(qs) - 1
    mask = np.zeros(len(q), dtype=bool)
    mask[order[first : last + 1]] = True
    return mask


def manual_affordance(
    cloud_robot: PointCloud,
    line_uv: ArrayLike,
    *,
    line_width_px: float = 6.0,
    box: BoxSpec | None = None,
    config: ExtractorConfig | None = None,
    min_points: int = 10,
    gap: float = 0.01,
    height_band: float = 0.04,
    segmentation: Segmentation | None = None,
    segment_tolerance: float = 0.008,
    min_share: float = 0.05,
    rim_rise: float = 0.01,
) -> GraspAffordance:
    """Step II: the grasp an operator asks for by drawing a line on the camera image.

    As in the paper, the points under the line are selected and their first two principal
    components orient the hand: the fingers close orthogonally to the first component in the
    horizontal plane (along the second), the hand approaches from above, and the grasp centre
    sits on the selected surface at the selection's centroid. So a line drawn along a pipe asks
    for a grasp across the pipe. The line is usually thinner than the object, so the width
    comes from the cloud around the selection: the points of the slice across the centroid that
    are connected to the selection (no gap above ``gap``) within ``height_band`` of its top.
    The width is reported even if it exceeds the hand's opening (the score's fit term is 0
    then); the operator decides.

    Args:
        cloud_robot: Organised cloud (with ``pixels``) in the robot frame, z up.
        line_uv: Polyline on the camera image, shape (K, 2), K >= 2, (u, v) pixels.
        line_width_px: Full width of the drawn line, pixels.
        box: The box, if known: points on its floor and walls (within 5 mm) are neither
            selected nor counted in the width, and its floor limits how deep the centre goes.
        config: Slice width, clearance, tilt and push depth; defaults if None.
        min_points: Fewest points the line must select.
        gap: Largest gap between neighbouring points across the object, m.
        height_band: Points lower than the selection's top by more than this are not part of
            the object's width, m.
        segmentation: The look's segmentation, if any: the grasp then carries the segments
            of the points it closes around (``segment``, and ``parts`` when several), so the
            motion planner knows which seen points are the object the hand is meant to touch
            and which are other objects to avoid. Without it ``segment`` is -1 and every seen
            point is an obstacle.
        segment_tolerance: A point of the grasp's slice takes the label of the nearest point
            of ``segmentation`` within this distance, m (about twice its voxel size).
        min_share: A segment is one of the grasp's when it labels at least this fraction
            of the slice's labelled points.
        rim_rise: When the slice's highest points (its rims) would put the grasp centre more
            than this above the grasp under the middle of the slice, the grasp is taken under
            the rims, coming straight down, m.

    Returns:
        One affordance with ``source="manual"``; ``segment=-1`` without ``segmentation``.

    Raises:
        InputError: If the line is malformed, selects fewer than ``min_points`` points, or the
            cloud has no pixels or is not in the robot frame.
    """
    cfg = config if config is not None else ExtractorConfig()
    if cloud_robot.frame != "robot":
        raise InputError(
            f"manual_affordance needs the cloud in the robot frame, got frame "
            f"{cloud_robot.frame!r}; transform it with the scene's T_robot_camera first"
        )
    if not 0.0 < min_share <= 1.0:
        raise InputError(f"min_share must be in (0, 1], got {min_share!r}")
    if not isinstance(min_points, int) or min_points < 3:
        raise InputError(f"min_points must be an integer >= 3, got {min_points!r}")
    for name, value in (
        ("gap", gap),
        ("height_band", height_band),
        ("segment_tolerance", segment_tolerance),
        ("rim_rise", rim_rise),
    ):
        if not math.isfinite(value) or value <= 0:
            raise InputError(f"{name} must be a positive length in m, got {value!r}")
    mask = points_under_line(cloud_robot, line_uv, line_width_px=line_width_px)
    n_selected = int(mask.sum())
    if n_selected < min_points:
        raise InputError(
            f"the line selects {n_selected} point(s), fewer than the {min_points} needed; "
            "draw it over an object in the image"
        )
    points = cloud_robot.points.astype(np.float64)
    if box is not None:
        # The box's floor and walls are no object: they never count as selected or as width.
        on_box = ~box.contains(points, margin=0.005) | (points[:, 2] <= box.floor_z + 0.005)
        mask &= ~on_box
        if int(mask.sum()) < min_points:
            raise InputError(
                f"the line selects {int(mask.sum())} point(s) of objects (and {n_selected} with "
                f"the box's floor and walls), fewer than the {min_points} needed; draw it over "
                "an object in the image"
            )
        n_selected = int(mask.sum())
    selected = points[mask]
    axes = pca(selected)
    closing = closing_from_principal_axes(axes.axes[:, 0], axes.axes[:, 1])
    axis = right_of(closing)
    t_center = float(axes.mean[:2] @ axis[:2])
    q0 = float(np.median(selected[:, :2] @ closing[:2]))
    top = float(np.quantile(selected[:, 2], 0.9))

    t = points[:, :2] @ axis[:2]
    q = points[:, :2] @ closing[:2]
    near = (
        (np.abs(t - t_center) <= cfg.slice_width / 2)
        & (np.abs(q - q0) <= cfg.max_opening)
        & (points[:, 2] >= top - height_band)
    )
    if box is not None:
        near &= ~on_box
    near |= mask & (np.abs(t - t_center) <= cfg.slice_width / 2)
    candidates = np.flatnonzero(near)
    if len(candidates) == 0:
        raise InputError("the selected points leave no slice across their centre to grasp")
    obj = points[candidates[_run_around(q[candidates], q0, gap)]]

    def across(top_of_all: bool) -> GraspAffordance | None:
        return grasp_in_slice(
            obj,
            None,
            t_center=t_center,
            axis=axis,
            closing=closing,
            floor_z=None if box is None else box.floor_z,
            config=cfg,
            segment=-1,
            source="manual",
            n_segment_points=n_selected,
            enforce_opening=False,
            top_of_all=top_of_all,
        )

    g = across(False)
    # The palm cannot pass the highest part of what the fingers close around: across a U
    # profile (a cable canal's walls above its floor) the grasp sits under the rims' top,
    # not under the floor between them.
    rims = across(True)
    if g is not None and rims is not None and rims.position[2] > g.position[2] + rim_rise:
        g = rims
    if g is None:
        raise InputError(
            f"the {n_selected} selected points give no grasp: too few points near their centre "
            f"(need {cfg.min_slice_points} within {cfg.slice_width / 2} m); draw a longer line"
        )
    if segmentation is not None:
        segment, parts = _segments_of(obj, segmentation, segment_tolerance, min_share)
        g = g.with_(segment=segment, parts=parts)
    return g


def _segments_of(
    points: NDArray[np.float64], segmentation: Segmentation, tolerance: float, min_share: float
) -> tuple[int, tuple[int, ...]]:
    """The segment most of ``points`` (robot frame) lie on, and every segment labelling at
    least ``min_share`` of them when there are several: (-1, ()) when none is near."""
    cloud = np.asarray(segmentation.cloud.points, dtype=np.float64)
    if len(cloud) == 0 or len(points) == 0:
        return -1, ()
    dist, idx = cKDTree(cloud).query(points, distance_upper_bound=tolerance)
    near = np.isfinite(dist)
    labels = np.asarray(segmentation.labels)[idx[near]]
    labels = labels[labels >= 0]
    if len(labels) == 0:
        return -1, ()
    values, counts = np.unique(labels, return_counts=True)
    main = int(values[int(np.argmax(counts))])
    keep = tuple(int(v) for v in values[counts >= min_share * len(labels)])
    return main, keep if len(keep) > 1 else ()
