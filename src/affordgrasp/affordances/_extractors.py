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
    horizontal_unit,
    left_of,
    right_of,
)
from affordgrasp.affordances._config import ExtractorConfig
from affordgrasp.affordances._geometry import oriented_bounding_box, pca
from affordgrasp.affordances._types import GraspAffordance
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
        i0, i1 = np.flatnonzero(np.abs(obb.R[2]) < 0.5)[:2]  # sorted by extent, descending
        if _too_small(len(p), float(obb.extent[i0]), cfg):
            return []
        pick = i0
        if obb.extent[i0] - obb.extent[i1] <= cfg.equal_axes_tolerance * obb.extent[i0]:
            pick = (i0, i1)[int(rng.integers(2))]
        axis = horizontal_unit(obb.R[:, pick])
        assert axis is not None  # a horizontal OOBB axis
        closing = left_of(axis)
        t = p[:, :2] @ axis[:2]
        t_lo, t_hi = float(t.min()), float(t.max())
        length = t_hi - t_lo
        margin = min(cfg.end_margin, length / 2)
        count = 1 + int(np.floor((length - 2 * margin) / cfg.interval + 1e-9))
        centers = (t_lo + t_hi) / 2 + (np.arange(count) - (count - 1) / 2) * cfg.interval
        out = []
        for tc in centers:
            g = grasp_in_slice(
                p,
                n,
                t_center=float(tc),
                axis=axis,
                closing=closing,
                floor_z=box.floor_z,
                config=cfg,
                segment=segment,
                source="oobb",
                n_segment_points=len(p),
            )
            if g is not None:
                out.append(g)
        return out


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
            t_center=float(axes.mean[:2] @ axis[:2]),
            axis=axis,
            closing=closing,
            floor_z=box.floor_z,
            config=self.config,
            segment=segment,
            source="pca",
            n_segment_points=len(p),
        )
        return [] if g is None else [g]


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
    out: list[GraspAffordance] = []
    for label, idx in enumerate(segmentation.segment_indices()):
        if len(idx) < cfg.min_points:
            continue
        for e in chosen:
            out.extend(e.extract(points[idx], normals[idx], label, box=box, rng=rng))
    return [g.with_(id=i) for i, g in enumerate(out)]
