"""Step III: grasp candidates on every segment, by named extractors."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances._candidates import (
    check_segment,
    closing_from_principal_axes,
    grasp_arrays_in_groups,
    grasp_in_slice,
    grasps_in_slices,
    horizontal_unit,
    left_of,
    right_of,
)
from affordgrasp.affordances._config import ExtractorConfig
from affordgrasp.affordances._geometry import (
    OrientedBox,
    _oriented_boxes,
    _principal_axes,
    oriented_bounding_box,
    pca,
)
from affordgrasp.affordances._types import AffordanceSource, GraspAffordance
from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec

if TYPE_CHECKING:  # only a type here; keeps step III importable without step I's modules
    from affordgrasp.perception import Segmentation


@runtime_checkable
class AffordanceExtractor(Protocol):
    """Turns one segment into grasp candidates; register variants with `register_extractor`."""

    @property
    def name(self) -> str:
        """The name it is registered under (and writes into ``GraspAffordance.source``)."""
        ...

    def extract(
        self,
        points_robot: NDArray[np.floating],
        normals: NDArray[np.floating],
        segment: int,
        *,
        box: BoxSpec,
        rng: np.random.Generator,
    ) -> list[GraspAffordance]:
        """Grasp candidates on one segment.

        Args:
            points_robot: The segment's points, shape (M, 3), m, robot frame (z up).
            normals: Their unit normals, shape (M, 3), towards the camera.
            segment: The segment's label, written into every candidate.
            box: The box the segment lies in.
            rng: Source of every random choice, for repeatable runs.

        Returns:
            Candidates with ``support`` 1 and ``id`` -1; empty if the segment affords none.
        """
        ...


ExtractorFactory = Callable[[ExtractorConfig], AffordanceExtractor]
_REGISTRY: dict[str, ExtractorFactory] = {}
_F = TypeVar("_F", bound=ExtractorFactory)


def register_extractor(name: str, *, replace: bool = False) -> Callable[[_F], _F]:
    """Decorator that registers an extractor factory (a class taking ``config``) by name.

    Raises:
        InputError: If ``name`` is empty or already taken and ``replace`` is False.
    """
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"extractor name must be a non-empty string, got {name!r}")

    def decorate(factory: _F) -> _F:
        if name in _REGISTRY and not replace:
            raise InputError(
                f"an extractor named {name!r} is already registered; pass replace=True to swap it"
            )
        _REGISTRY[name] = factory
        return factory

    return decorate


def extractor_names() -> tuple[str, ...]:
    """Names of the registered extractors, in registration order."""
    return tuple(_REGISTRY)


def get_extractor(name: str, config: ExtractorConfig | None = None) -> AffordanceExtractor:
    """The registered extractor ``name`` built with ``config`` (defaults if None)."""
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise InputError(
            f"no affordance extractor named {name!r}; registered: {', '.join(_REGISTRY)}"
        ) from None
    return factory(config if config is not None else ExtractorConfig())


def _oobb_axis(
    obb: OrientedBox, config: ExtractorConfig, rng: np.random.Generator
) -> NDArray[np.float64]:
    """The OOBB's longest horizontal axis (unit, z = 0), or a random one of the two horizontal
    axes when their lengths are equal within ``equal_axes_tolerance``."""
    i0, i1 = np.flatnonzero(np.abs(obb.R[2]) < 0.5)[:2]  # sorted by extent, descending
    pick = i0
    if obb.extent[i0] - obb.extent[i1] <= config.equal_axes_tolerance * obb.extent[i0]:
        pick = (i0, i1)[int(rng.integers(2))]
    axis = horizontal_unit(obb.R[:, pick])
    assert axis is not None  # a horizontal OOBB axis
    return axis


def _candidate_centers(t: NDArray[np.float64], config: ExtractorConfig) -> NDArray[np.float64]:
    """Candidate positions along an axis: ``interval`` apart, centred on the points' span."""
    t_lo, t_hi = float(t.min()), float(t.max())
    length = t_hi - t_lo
    margin = min(config.end_margin, length / 2)
    count = 1 + int(np.floor((length - 2 * margin) / config.interval + 1e-9))
    out = np.asarray(
        (t_lo + t_hi) / 2 + (np.arange(count) - (count - 1) / 2) * config.interval,
        dtype=np.float64,
    )
    return out


def ridge_grasps(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    segment: int,
    *,
    floor_z: float | None,
    config: ExtractorConfig,
) -> list[GraspAffordance]:
    """Grasps across the top ridge of a segment that is too wide for the hand in every slice.

    A plate leaning against the wall or on other objects, or a wide canal, cannot be grasped
    across its OOBB, but its highest band (``ridge_band`` below its top) often is narrow: the
    upper edge of the plate. Candidates lie along that band's long axis, closing across it.
    When the band is as wide as the segment (a plate lying flat), candidates lie along its two
    long edges instead, on strips ``edge_width`` wide, closing across the edge: a plate resting
    on other objects can be taken by its rim.
    """
    if config.ridge_band <= 0 or len(points) < config.min_points:
        return []
    band = points[:, 2] >= points[:, 2].max() - config.ridge_band
    pb, nb = points[band], normals[band]
    if len(pb) < 2 * config.min_slice_points:
        return []
    obb = oriented_bounding_box(pb)
    i0, i1 = np.flatnonzero(np.abs(obb.R[2]) < 0.5)[:2]
    axis = horizontal_unit(obb.R[:, i0])
    if axis is None:
        return []
    strips = [np.ones(len(pb), dtype=bool)]
    if obb.extent[i1] + config.clearance > config.max_opening:
        # Too wide even at its top (a plate lying flat): its two long edges, a strip each.
        if config.edge_width <= 0:
            return []
        across = (pb - obb.center) @ obb.R[:, i1]
        half = obb.extent[i1] / 2
        strips = [across >= half - config.edge_width, across <= -half + config.edge_width]
    out: list[GraspAffordance] = []
    for strip in strips:
        if np.count_nonzero(strip) < 2 * config.min_slice_points:
            continue
        ps, ns = pb[strip], nb[strip]
        out += grasps_in_slices(
            ps,
            ns,
            t_centers=_candidate_centers(ps @ axis, config),
            axis=axis,
            closing=left_of(axis),
            floor_z=floor_z,
            config=config,
            segment=segment,
            source="ridge",
            n_segment_points=len(points),
        )
    return out


def _too_small(n_points: int, horizontal_size: float, config: ExtractorConfig) -> bool:
    return n_points < config.min_points or horizontal_size < config.min_size


@register_extractor("oobb")
@dataclass(frozen=True)
class OobbExtractor:
    """Candidates at fixed intervals along the longest horizontal axis of the segment's OOBB.

    The paper takes "the largest axis of the OOBB". The hand approaches from above, so the
    vertical axis (only the visible height) is never a candidate line; of the two horizontal
    axes of :func:`oriented_bounding_box` the longer is used, or a random one of the two
    (drawn from ``rng``) when they are equal within ``equal_axes_tolerance``. Candidates are
    ``interval`` apart and centred on the segment; the fingers close horizontally across the
    axis. Slices wider than the hand are skipped, so a segment gives nothing only if no slice
    fits.
    """

    config: ExtractorConfig = field(default_factory=ExtractorConfig)
    name: ClassVar[str] = "oobb"

    def extract(
        self,
        points_robot: NDArray[np.floating],
        normals: NDArray[np.floating],
        segment: int,
        *,
        box: BoxSpec,
        rng: np.random.Generator,
    ) -> list[GraspAffordance]:
        """Candidates along the OOBB's longest horizontal axis; see :class:`AffordanceExtractor`."""
        p, n = check_segment(points_robot, normals, "oobb extractor")
        if len(p) == 0:
            return []
        cfg = self.config
        obb = oriented_bounding_box(p)
        if _too_small(len(p), float(obb.extent[np.abs(obb.R[2]) < 0.5].max()), cfg):
            return []
        axis = _oobb_axis(obb, cfg, rng)
        closing = left_of(axis)
        out = grasps_in_slices(
            p,
            n,
            t_centers=_candidate_centers(p @ axis, cfg),
            axis=axis,
            closing=closing,
            floor_z=box.floor_z,
            config=cfg,
            segment=segment,
            source="oobb",
            n_segment_points=len(p),
        )
        if out or n is None:
            return out
        return ridge_grasps(p, n, segment, floor_z=box.floor_z, config=cfg)


@register_extractor("pca")
@dataclass(frozen=True)
class PcaExtractor:
    """One candidate at the segment's centroid, closing orthogonally to the first principal
    component (along the second's horizontal projection), as the manual mode does.

    See :func:`closing_from_principal_axes` for how a tilted first component is handled.
    """

    config: ExtractorConfig = field(default_factory=ExtractorConfig)
    name: ClassVar[str] = "pca"

    def extract(
        self,
        points_robot: NDArray[np.floating],
        normals: NDArray[np.floating],
        segment: int,
        *,
        box: BoxSpec,
        rng: np.random.Generator,
    ) -> list[GraspAffordance]:
        """The candidate across the first principal component; see :class:`AffordanceExtractor`."""
        p, n = check_segment(points_robot, normals, "pca extractor")
        if len(p) < self.config.min_points:
            return []
        obb = oriented_bounding_box(p)
        if _too_small(len(p), float(obb.extent[np.abs(obb.R[2]) < 0.5].max()), self.config):
            return []
        axes = pca(p)
        closing = closing_from_principal_axes(axes.axes[:, 0], axes.axes[:, 1])
        axis = right_of(closing)
        g = grasp_in_slice(
            p,
            n,
            t_center=float(axes.mean @ np.array([axis[0], axis[1], 0.0])),
            axis=axis,
            closing=closing,
            floor_z=box.floor_z,
            config=self.config,
            segment=segment,
            source="pca",
            n_segment_points=len(p),
        )
        return [] if g is None else [g]


@dataclass(frozen=True)
class _Slices:
    """The slices one extractor takes of every segment, and the points in each.

    Attributes:
        segment: (G,) position of each slice's segment in the segment list.
        k: (G,) index of the slice along its segment (0 for the pca slice).
        t: (G,) slice position along its axis, m.
        axis: (G, 3) horizontal unit axis the slice is taken along.
        closing: (G, 3) horizontal unit closing direction.
        point: (P,) members: position in the concatenated segment points.
        slice: (P,) members: slice of each, in [0, G).
    """

    segment: NDArray[np.intp]
    k: NDArray[np.intp]
    t: NDArray[np.float64]
    axis: NDArray[np.float64]
    closing: NDArray[np.float64]
    point: NDArray[np.intp]
    slice: NDArray[np.intp]


def _horizontal_units(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`horizontal_unit` of (S, 3) vectors that are known to be nearly horizontal."""
    h = np.column_stack([v[:, 0], v[:, 1], np.zeros(len(v))])
    out: NDArray[np.float64] = h / np.linalg.norm(h, axis=1, keepdims=True)
    return out


def _oobb_slices(
    xy: NDArray[np.float64],
    owner: NDArray[np.intp],
    starts: NDArray[np.intp],
    axis: NDArray[np.float64],
    ok: NDArray[np.bool_],
    config: ExtractorConfig,
) -> _Slices:
    """The OOBB extractor's slices of every segment where ``ok``, as in ``OobbExtractor``:
    centred on the span along ``axis`` (S, 3), ``interval`` apart (``_candidate_centers``).

    Args:
        xy: (M, 2) horizontal coordinates of all segments' points, segment after segment, m.
        owner: (M,) segment of each point.
        starts: (S,) first point of each segment.
        axis: (S, 3) each segment's horizontal unit axis.
        ok: (S,) segments that get candidates.
        config: Interval, margins and slice width.
    """
    t = xy[:, 0] * axis[owner, 0] + xy[:, 1] * axis[owner, 1]
    t_lo, t_hi = np.minimum.reduceat(t, starts), np.maximum.reduceat(t, starts)
    length = t_hi - t_lo
    margin = np.minimum(config.end_margin, length / 2)
    count = 1 + np.floor((length - 2 * margin) / config.interval + 1e-9).astype(np.intp)
    count[~ok] = 0
    first = np.cumsum(count) - count  # (S,) first slice of each segment
    segment = np.repeat(np.arange(len(count)), count)
    k = np.arange(int(count.sum())) - first[segment]
    centers = (t_lo + t_hi)[segment] / 2 + (k - (count[segment] - 1) / 2) * config.interval
    # Each point's nearest centre; with overlapping slices its neighbours' too.
    has = np.flatnonzero(ok[owner])
    own = owner[has]
    nearest = np.rint((t[has] - centers[first[own]]) / config.interval).astype(np.intp)
    reach = (
        0
        if config.interval >= config.slice_width
        else math.ceil(config.slice_width / config.interval)
    )
    points, slices = [], []
    for shift in range(-reach, reach + 1):
        kk = nearest + shift
        if reach == 0:
            kk = np.clip(kk, 0, count[own] - 1)
        inside = (kk >= 0) & (kk < count[own])
        g = first[own] + np.where(inside, kk, 0)
        inside &= np.abs(t[has] - centers[g]) <= config.slice_width / 2
        points.append(has[inside])
        slices.append(g[inside])
    axis_g = axis[segment]
    closing_g = np.column_stack([-axis_g[:, 1], axis_g[:, 0], np.zeros(len(segment))])
    return _Slices(
        segment, k, centers, axis_g, closing_g, np.concatenate(points), np.concatenate(slices)
    )


def _pca_slices(
    points: NDArray[np.float64],
    sizes: NDArray[np.intp],
    owner: NDArray[np.intp],
    ok: NDArray[np.bool_],
    config: ExtractorConfig,
) -> _Slices:
    """The PCA extractor's one slice of every segment where ``ok``, as in ``PcaExtractor``:
    through the centroid, across :func:`closing_from_principal_axes` of its first two
    principal components.

    Args:
        points: (M, 3) all segments' points, segment after segment, m.
        sizes: (S,) number of points of each segment.
        owner: (M,) segment of each point.
        ok: (S,) segments that get candidates.
        config: Slice width.
    """
    mean, axes, _ = _principal_axes(points, sizes)
    first, second = axes[:, :, 0], axes[:, :, 1]
    n1 = np.linalg.norm(np.column_stack([first[:, :2], np.zeros(len(sizes))]), axis=1)
    n2 = np.linalg.norm(np.column_stack([second[:, :2], np.zeros(len(sizes))]), axis=1)
    closing = np.zeros((len(sizes), 3))
    closing[:, 0] = 1.0  # a vertical first and second component: any direction
    use2 = (n1 < 0.3) & (n2 > 1e-6)
    closing[use2, :2] = second[use2, :2] / n2[use2, None]
    use1 = n1 >= 0.3
    closing[use1, 0] = -first[use1, 1] / n1[use1]
    closing[use1, 1] = first[use1, 0] / n1[use1]
    axis = np.column_stack([closing[:, 1], -closing[:, 0], np.zeros(len(sizes))])  # right_of
    t_center = np.einsum("sd,sd->s", mean, axis)
    t = points[:, 0] * axis[owner, 0] + points[:, 1] * axis[owner, 1]
    member = np.flatnonzero(ok[owner] & (np.abs(t - t_center[owner]) <= config.slice_width / 2))
    segment = np.flatnonzero(ok)
    slice_of = np.cumsum(ok) - 1
    return _Slices(
        segment,
        np.zeros(len(segment), dtype=np.intp),
        t_center[segment],
        axis[segment],
        closing[segment],
        member,
        slice_of[owner[member]],
    )


def _builtin_batch(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    segments: list[tuple[int, NDArray[np.intp]]],
    chosen: Sequence[OobbExtractor | PcaExtractor],
    *,
    box: BoxSpec,
    rng: np.random.Generator,
) -> list[GraspAffordance]:
    """The built-in extractors over all segments at once: the same candidates, in the same
    order and with the same random draws as calling each extractor per segment, but with the
    boxes, axes and slices of every segment computed together and all slices reduced in one
    pass (see ``grasp_arrays_in_groups``); ids are assigned (list index)."""
    if not segments:
        return []
    cfg = chosen[0].config
    labels = [label for label, _ in segments]
    sizes = np.array([len(idx) for _, idx in segments], dtype=np.intp)
    member = np.concatenate([idx for _, idx in segments])  # segment after segment
    owner = np.repeat(np.arange(len(segments)), sizes)
    starts = (np.cumsum(sizes) - sizes).astype(np.intp)
    P = points[member]
    _, R, extent = _oriented_boxes(P, sizes)
    rows = np.arange(len(segments))
    # The two horizontal box axes, longer first (the box's axes are sorted by extent).
    vertical = np.argmax(np.abs(R[:, 2, :]), axis=1)
    h0, h1 = np.where(vertical == 0, 1, 0), np.where(vertical == 2, 1, 2)
    e0, e1 = extent[rows, h0], extent[rows, h1]
    ok = (sizes >= cfg.min_points) & (e0 >= cfg.min_size)  # not _too_small
    # The random axis choice of _oobb_axis, drawn in the per-segment order.
    n_oobb = sum(isinstance(e, OobbExtractor) for e in chosen)
    pick = np.zeros((n_oobb, len(segments)), dtype=bool)
    for si in np.flatnonzero(ok & (e0 - e1 <= cfg.equal_axes_tolerance * e0)).tolist():
        for j in range(n_oobb):
            pick[j, si] = bool(rng.integers(2))
    per_extractor: list[_Slices] = []
    j = 0
    for e in chosen:
        if isinstance(e, OobbExtractor):
            axis = _horizontal_units(R[rows, :, np.where(pick[j], h1, h0)])
            per_extractor.append(_oobb_slices(P[:, :2], owner, starts, axis, ok, cfg))
            j += 1
        else:
            per_extractor.append(_pca_slices(P, sizes, owner, ok, cfg))
    # All slices in output order: by segment, then extractor, then slice along the segment.
    seg_of = np.concatenate([s.segment for s in per_extractor])
    if not len(seg_of):
        return []
    ext_of = np.concatenate([np.full(len(s.segment), ei) for ei, s in enumerate(per_extractor)])
    k_of = np.concatenate([s.k for s in per_extractor])
    order = np.lexsort((k_of, ext_of, seg_of))
    rank = np.empty(len(order), dtype=np.intp)
    rank[order] = np.arange(len(order))
    offsets = np.cumsum([0] + [len(s.segment) for s in per_extractor])
    slice_of = np.concatenate([rank[offsets[ei] + s.slice] for ei, s in enumerate(per_extractor)])
    point_of = np.concatenate([s.point for s in per_extractor])
    by_slice = np.argsort(slice_of * len(P) + point_of)  # members sorted by slice, then point
    slice_of, point_of = slice_of[by_slice], member[point_of[by_slice]]
    seg_of, ext_of = seg_of[order], ext_of[order]
    t_of = np.concatenate([s.t for s in per_extractor])[order]
    axis_of = np.concatenate([s.axis for s in per_extractor])[order]
    closing_of = np.concatenate([s.closing for s in per_extractor])[order]
    found = grasp_arrays_in_groups(
        points[point_of],
        normals[point_of],
        slice_of,
        t_centers=t_of,
        axes_h=axis_of,
        closings_h=closing_of,
        floor_z=box.floor_z,
        config=cfg,
        n_segment_points=sizes[seg_of],
    )
    sources: list[AffordanceSource] = [
        "oobb" if isinstance(e, OobbExtractor) else "pca" for e in chosen
    ]
    oobb_pos = next((ei for ei, e in enumerate(chosen) if isinstance(e, OobbExtractor)), None)
    out: list[GraspAffordance] = []
    seg_l, ext_l = seg_of.tolist(), ext_of.tolist()
    valid_l, fallback_l = found.valid.tolist(), found.fallback.tolist()
    run_start = 0  # len(out) when the current (segment, extractor) run began
    for g, (si, ei) in enumerate(zip(seg_l, ext_l, strict=True)):
        label, source = labels[si], sources[ei]
        if g == 0 or (seg_l[g - 1], ext_l[g - 1]) != (si, ei):
            run_start = len(out)
        if valid_l[g]:
            out.append(found.affordance(g, segment=label, source=source, id=len(out)))
        elif fallback_l[g]:
            idx = segments[si][1]
            a = grasp_in_slice(
                points[idx],
                normals[idx],
                t_center=float(t_of[g]),
                axis=axis_of[g],
                closing=closing_of[g],
                floor_z=box.floor_z,
                config=cfg,
                segment=label,
                source=source,
                n_segment_points=len(idx),
            )
            if a is not None:
                out.append(a.with_(id=len(out)))
        run_ends = g + 1 == len(seg_l) or (seg_l[g + 1], ext_l[g + 1]) != (si, ei)
        if ei == oobb_pos and run_ends and len(out) == run_start:
            # Too wide for the hand in every OOBB slice: its top ridge instead, as in
            # OobbExtractor.extract, after the segment's (missing) OOBB candidates.
            idx = segments[si][1]
            ridge = ridge_grasps(points[idx], normals[idx], label, floor_z=box.floor_z, config=cfg)
            out.extend(a.with_(id=len(out) + i) for i, a in enumerate(ridge))
    return out


def extract_affordances(
    segmentation: Segmentation,
    *,
    box: BoxSpec,
    extractors: Sequence[str | AffordanceExtractor] = ("oobb", "pca"),
    config: ExtractorConfig | None = None,
    rng: np.random.Generator | None = None,
) -> list[GraspAffordance]:
    """Step III: run the chosen extractors over every segment of one frame.

    Args:
        segmentation: Robot-frame cloud, labels and normals of one frame (step I).
        box: The box the objects lie in.
        extractors: Registered names (see :func:`extractor_names`) or extractor objects.
        config: Settings for the extractors named by string; defaults if None.
        rng: Random source for the extractors; ``default_rng(0)`` if None.

    Returns:
        Every candidate, segment by segment and extractor by extractor, ``id`` = list index.
    """
    if not extractors:
        raise InputError("extract_affordances needs at least one extractor")
    cfg = config if config is not None else ExtractorConfig()
    rng = rng if rng is not None else np.random.default_rng(0)
    chosen = [get_extractor(e, cfg) if isinstance(e, str) else e for e in extractors]
    points = segmentation.cloud.points.astype(np.float64)
    normals = np.asarray(segmentation.normals, dtype=np.float64)
    if len(segmentation.labels) != len(points) or normals.shape != points.shape:
        raise InputError(
            f"segmentation is inconsistent: {len(points)} points, "
            f"{len(segmentation.labels)} labels, normals of shape {normals.shape}"
        )
    segments = [
        (label, idx)
        for label, idx in enumerate(segmentation.segment_indices())
        if len(idx) >= cfg.min_points
    ]
    builtin = all(type(e) in (OobbExtractor, PcaExtractor) for e in chosen)
    if builtin and len({e.config for e in chosen}) == 1:  # type: ignore[attr-defined]
        return _builtin_batch(points, normals, segments, chosen, box=box, rng=rng)  # type: ignore[arg-type]
    out: list[GraspAffordance] = []
    for label, idx in segments:
        p_seg, n_seg = points[idx], normals[idx]
        for e in chosen:
            out.extend(e.extract(p_seg, n_seg, label, box=box, rng=rng))
    return [g.with_(id=i) for i, g in enumerate(out)]
