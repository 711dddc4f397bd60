"""Step III: grasp candidates on every segment, by named extractors."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances._candidates import (
    check_segment,
    closing_from_principal_axes,
    grasp_in_slice,
    grasps_in_groups,
    grasps_in_slices,
    horizontal_unit,
    left_of,
    right_of,
)
from affordgrasp.affordances._config import ExtractorConfig
from affordgrasp.affordances._geometry import (
    OrientedBox,
    oriented_bounding_box,
    oriented_bounding_boxes,
    pca,
    principal_axes_of_sets,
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
    """
    if config.ridge_band <= 0 or len(points) < config.min_points:
        return []
    band = points[:, 2] >= points[:, 2].max() - config.ridge_band
    pb, nb = points[band], normals[band]
    if len(pb) < 2 * config.min_slice_points:
        return []
    obb = oriented_bounding_box(pb)
    i0, i1 = np.flatnonzero(np.abs(obb.R[2]) < 0.5)[:2]
    if obb.extent[i1] + config.clearance > config.max_opening:
        return []
    axis = horizontal_unit(obb.R[:, i0])
    if axis is None:
        return []
    return grasps_in_slices(
        pb,
        nb,
        t_centers=_candidate_centers(pb @ axis, config),
        axis=axis,
        closing=left_of(axis),
        floor_z=floor_z,
        config=config,
        segment=segment,
        source="ridge",
        n_segment_points=len(points),
    )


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
    slices of every segment reduced together (see ``grasps_in_groups``)."""
    cfg = chosen[0].config
    half = cfg.slice_width / 2
    # Per group (one slice of one segment for one extractor): its members and its geometry.
    member_idx: list[NDArray[np.intp]] = []
    member_group: list[NDArray[np.intp]] = []
    g_t: list[float] = []
    g_axis: list[NDArray[np.float64]] = []
    g_closing: list[NDArray[np.float64]] = []
    g_segment: list[int] = []
    g_npts: list[int] = []
    g_source: list[str] = []
    g_order: list[tuple[int, int, int]] = []  # (segment position, extractor position, slice)

    def add_group(idx: NDArray[np.intp], tc: float, axis_h: NDArray[np.float64],
                  closing_h: NDArray[np.float64], label: int, n: int, source: str,
                  order: tuple[int, int, int]) -> None:  # fmt: skip
        member_idx.append(idx)
        member_group.append(np.full(len(idx), len(g_t), dtype=np.intp))
        g_t.append(tc)
        g_axis.append(axis_h)
        g_closing.append(closing_h)
        g_segment.append(label)
        g_npts.append(n)
        g_source.append(source)
        g_order.append(order)

    boxes = oriented_bounding_boxes([points[idx] for _, idx in segments])
    wants_pca = any(isinstance(e, PcaExtractor) for e in chosen)
    pcas = principal_axes_of_sets([points[idx] for _, idx in segments]) if wants_pca else []
    for si, (label, idx) in enumerate(segments):
        p = points[idx]
        obb = boxes[si]
        horizontal = np.flatnonzero(np.abs(obb.R[2]) < 0.5)[:2]
        longest = float(obb.extent[horizontal].max())
        if _too_small(len(p), longest, cfg):
            continue
        for ei, e in enumerate(chosen):
            if isinstance(e, OobbExtractor):
                axis = _oobb_axis(obb, cfg, rng)
                closing = left_of(axis)
                t = p @ axis
                centers = _candidate_centers(t, cfg)
                count = len(centers)
                if count > 1 and cfg.interval < cfg.slice_width:  # overlapping slices
                    for k, tc in enumerate(centers):
                        sel = idx[np.abs(t - tc) <= half]
                        add_group(sel, float(tc), axis, closing, label, len(p), "oobb", (si, ei, k))
                    continue
                k_of = np.zeros(len(p), dtype=np.intp)
                if count > 1:
                    k_of = np.clip(np.rint((t - centers[0]) / cfg.interval), 0, count - 1).astype(
                        np.intp
                    )
                inside = np.abs(t - centers[k_of]) <= half
                sel_idx, sel_k = idx[inside], k_of[inside]
                order = np.argsort(sel_k, kind="stable")
                sel_idx, sel_k = sel_idx[order], sel_k[order]
                bounds = np.searchsorted(sel_k, np.arange(count + 1))
                for k in range(count):
                    add_group(sel_idx[bounds[k] : bounds[k + 1]], float(centers[k]), axis,
                              closing, label, len(p), "oobb", (si, ei, k))  # fmt: skip
            else:
                axes = pcas[si]
                closing = closing_from_principal_axes(axes.axes[:, 0], axes.axes[:, 1])
                axis = right_of(closing)
                tc = float(axes.mean @ axis)
                sel = idx[np.abs(p @ axis - tc) <= half]
                add_group(sel, tc, axis, closing, label, len(p), "pca", (si, ei, 0))
    if not g_t:
        return []
    all_idx = np.concatenate(member_idx)
    all_group = np.concatenate(member_group)
    found: list[GraspAffordance | None] = [None] * len(g_t)
    sources: tuple[AffordanceSource, ...] = ("oobb", "pca")
    for source in sources:
        groups = np.array([k for k, src in enumerate(g_source) if src == source], dtype=np.intp)
        if not len(groups):
            continue
        local = np.full(len(g_t), -1, dtype=np.intp)
        local[groups] = np.arange(len(groups))
        keep = local[all_group] >= 0
        gi, mi = local[all_group[keep]], all_idx[keep]
        res = grasps_in_groups(
            points[mi],
            normals[mi],
            gi,
            t_centers=np.array(g_t)[groups],
            axes_h=np.array(g_axis)[groups],
            closings_h=np.array(g_closing)[groups],
            floor_z=box.floor_z,
            config=cfg,
            segments=np.array(g_segment)[groups],
            n_segment_points=np.array(g_npts)[groups],
            source=source,
        )
        for j, k in enumerate(groups):
            g = res[j]
            if g is None and res.fallback[j]:
                seg_idx = dict(segments)[g_segment[k]]
                g = grasp_in_slice(
                    points[seg_idx],
                    normals[seg_idx],
                    t_center=g_t[k],
                    axis=g_axis[k],
                    closing=g_closing[k],
                    floor_z=box.floor_z,
                    config=cfg,
                    segment=g_segment[k],
                    source=source,
                    n_segment_points=g_npts[k],
                )
            found[k] = g
    # Segments too wide for the hand in every OOBB slice get their top ridge instead, as in
    # OobbExtractor.extract; the ridges go after the segment's other candidates.
    ridges: dict[int, list[GraspAffordance]] = {}
    oobb_pos = next((ei for ei, e in enumerate(chosen) if isinstance(e, OobbExtractor)), None)
    if oobb_pos is not None:
        got: dict[int, bool] = {}
        for k, (si, ei, _) in enumerate(g_order):
            if ei == oobb_pos:
                got[si] = got.get(si, False) or found[k] is not None
        for si, ok in got.items():
            if not ok:
                label, idx = segments[si]
                ridges[si] = ridge_grasps(
                    points[idx], normals[idx], label, floor_z=box.floor_z, config=cfg
                )
    ranked = sorted(range(len(g_t)), key=lambda k: g_order[k])
    out: list[GraspAffordance] = []
    for pos, k in enumerate(ranked):
        g = found[k]
        if g is not None:
            out.append(g)
        si, ei, _ = g_order[k]
        if ei == oobb_pos and si in ridges:
            last_of_extractor = pos + 1 == len(ranked) or g_order[ranked[pos + 1]][:2] != (si, ei)
            if last_of_extractor:
                out.extend(ridges.pop(si))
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
    out: list[GraspAffordance] = []
    builtin = all(type(e) in (OobbExtractor, PcaExtractor) for e in chosen)
    if builtin and len({e.config for e in chosen}) == 1:  # type: ignore[attr-defined]
        out = _builtin_batch(points, normals, segments, chosen, box=box, rng=rng)  # type: ignore[arg-type]
    else:
        for label, idx in segments:
            p_seg, n_seg = points[idx], normals[idx]
            for e in chosen:
                out.extend(e.extract(p_seg, n_seg, label, box=box, rng=rng))
    return [g.with_(id=i) for i, g in enumerate(out)]
