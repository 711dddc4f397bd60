"""Grasps around whole objects that region growing split into several segments.

Region growing parts a cluster along its creases, so a cable canal lying open side up is three
segments (its floor and two walls) and a bracket two (its legs). Every extractor closes the hand
across one segment at a time: across a 4 mm wall, or across the floor between the walls, low
over the box floor where the fingers cannot close under it. A person takes such an object by
closing the hand around all of it. These candidates do that: across each Euclidean cluster
(step I's first half) made of several segments, in slices along its footprint's longer axis, as
the ``oobb`` extractor slices a segment, wherever a slice holds more than one segment and fits
in the hand.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from affordgrasp.affordances._candidates import grasp_in_slice, horizontal_unit, left_of
from affordgrasp.affordances._config import ExtractorConfig
from affordgrasp.affordances._extractors import _candidate_centers
from affordgrasp.affordances._geometry import _oriented_boxes
from affordgrasp.affordances._types import GraspAffordance
from affordgrasp.geometry import BoxSpec

if TYPE_CHECKING:  # only a type here; keeps step III importable without step I's modules
    from affordgrasp.perception import Segmentation

__all__ = ["whole_object_affordances"]


def whole_object_affordances(
    segmentation: Segmentation,
    *,
    box: BoxSpec,
    config: ExtractorConfig | None = None,
    first_id: int = 0,
) -> list[GraspAffordance]:
    """Candidates that close around every segment of a Euclidean cluster at once.

    Each slice's grasp closes across the slice's whole extent, its centre ``push_depth`` below
    the top of the slice's points (:func:`grasp_in_slice` with ``top_of_all``), with
    ``source="whole"``, ``parts`` the segments in the slice and ``segment`` the one with most
    points there. Slices holding one segment only are left out: the extractors already give
    that grasp. A segmentation without clusters gives none.

    Args:
        segmentation: One frame's segmentation (step I), with ``clusters``.
        box: The box the objects lie in (its floor bounds the push depth).
        config: Slice spacing, hand opening and scoring; the extractors' defaults if None.
        first_id: Id of the first candidate; the rest count up.
    """
    cfg = config if config is not None else ExtractorConfig()
    clusters = segmentation.clusters
    if clusters is None or not len(clusters):
        return []
    points = segmentation.cloud.points.astype(np.float64)
    normals = np.asarray(segmentation.normals, dtype=np.float64)
    labels = segmentation.labels
    keep = (labels >= 0) & (clusters >= 0)
    if not keep.any():
        return []
    # Clusters holding two segments or more, from the distinct (cluster, segment) pairs.
    n_labels = int(labels.max()) + 1
    pairs = np.unique(clusters[keep].astype(np.int64) * n_labels + labels[keep])
    owners, n_parts = np.unique(pairs // n_labels, return_counts=True)
    groups = []
    for c in owners[n_parts >= 2].tolist():
        idx = np.flatnonzero(keep & (clusters == c))
        if len(idx) >= cfg.min_points:
            groups.append(idx)
    if not groups:
        return []
    # Every cluster's footprint box in one batched pass (as the extractors do for segments).
    sizes = np.array([len(idx) for idx in groups], dtype=np.intp)
    _, Rs, extents = _oriented_boxes(points[np.concatenate(groups)], sizes)
    out: list[GraspAffordance] = []
    for idx, R, extent in zip(groups, Rs, extents, strict=True):
        horizontal = np.flatnonzero(np.abs(R[2]) < 0.5)[:2]  # longer first
        if extent[horizontal[1]] + cfg.clearance > cfg.max_opening:
            continue  # no slice across the cluster fits in the hand
        axis = horizontal_unit(R[:, horizontal[0]])
        assert axis is not None  # a horizontal box axis
        closing = left_of(axis)
        p, n, lab = points[idx], normals[idx], labels[idx]
        t = p @ axis
        for tc in _candidate_centers(t, cfg).tolist():
            in_slice = np.abs(t - tc) <= cfg.slice_width / 2
            parts, counts = np.unique(lab[in_slice], return_counts=True)
            if len(parts) < 2:
                continue
            g = grasp_in_slice(
                p,
                n,
                t_center=tc,
                axis=axis,
                closing=closing,
                floor_z=box.floor_z,
                config=cfg,
                segment=int(parts[np.argmax(counts)]),
                source="whole",
                n_segment_points=len(p),
                top_of_all=True,
            )
            if g is not None:
                out.append(g.with_(id=first_id + len(out), parts=tuple(parts.tolist())))
    return out
