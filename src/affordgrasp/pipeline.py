"""Steps I-III and the temporal filter, joined: one camera frame in, filtered affordances out.

``Pipeline`` is what ``affordgrasp extract`` runs and what the robot loop calls every frame.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from affordgrasp.affordances import (
    ExtractorConfig,
    GraspAffordance,
    TemporalCluster,
    TemporalFilter,
    TemporalFilterConfig,
    extract_affordances,
    whole_object_affordances,
)
from affordgrasp.errors import BoxEmptyError, InputError
from affordgrasp.io import PointCloud, SceneSpec
from affordgrasp.perception import (
    PreprocessConfig,
    Segmentation,
    SegmentationConfig,
    segment_frame,
)


@dataclass(frozen=True, kw_only=True)
class PipelineConfig:
    """Every knob of steps I-III and the filter, with defaults that need no tuning per scene.

    Attributes:
        preprocess: Transform, crop, voxel and outlier settings (step I).
        segmentation: Euclidean clustering and region growing settings (step I).
        extractor: Candidate spacing, hand opening and scoring (step III).
        extractors: Names of the registered extractors to run on every segment.
        whole_objects: Also propose grasps around whole objects seen as several segments
            (``whole_object_affordances``).
        temporal: Window and support of the temporal filter.
    """

    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    extractor: ExtractorConfig = field(default_factory=ExtractorConfig)
    extractors: tuple[str, ...] = ("oobb", "pca")
    whole_objects: bool = True
    temporal: TemporalFilterConfig = field(default_factory=TemporalFilterConfig)

    def __post_init__(self) -> None:
        if not self.extractors:
            raise InputError("PipelineConfig.extractors must name at least one extractor")


@dataclass(frozen=True)
class FrameResult:
    """What one frame produced.

    Attributes:
        segmentation: The segmented robot-frame cloud, or None when the box was empty.
        candidates: This frame's unfiltered grasp candidates.
        affordances: The filter's representatives after this frame (ids assigned), their
            ``segment`` labels those of this frame's ``segmentation`` (see
            :func:`labels_in_frame`).
        processing_ms: Time spent on this frame (steps I-III and the filter), ms.
    """

    segmentation: Segmentation | None
    candidates: list[GraspAffordance]
    affordances: list[GraspAffordance]
    processing_ms: float


class Pipeline:
    """Processes a stream of camera frames of one box into filtered grasp affordances.

    Args:
        scene: Camera pose, box and camera model.
        config: Pipeline settings.
        seed: Seeds the random choice between equal OOBB axes, for repeatable runs.
    """

    def __init__(
        self, scene: SceneSpec, *, config: PipelineConfig | None = None, seed: int = 0
    ) -> None:
        self.scene = scene
        self.config = config if config is not None else PipelineConfig()
        self._rng = np.random.default_rng(seed)
        self._filter = TemporalFilter(self.config.temporal)
        self._affordances: list[GraspAffordance] = []

    def __repr__(self) -> str:
        return f"Pipeline(box={self.scene.box!r}, extractors={self.config.extractors})"

    @property
    def affordances(self) -> list[GraspAffordance]:
        """The current filtered affordances, labelled in the last frame's segmentation."""
        return list(self._affordances)

    def reset(self) -> None:
        """Forget past frames (after the scene changed, e.g. after a grasp)."""
        self._filter.reset()
        self._affordances = []

    def segment(self, cloud_camera: PointCloud) -> Segmentation:
        """Step I only: robot frame, crop, clean and segment one frame."""
        return segment_frame(
            cloud_camera,
            self.scene.T_robot_camera,
            self.scene.box,
            preprocess_config=self.config.preprocess,
            segmentation_config=self.config.segmentation,
        )

    def process(self, cloud_camera: PointCloud) -> FrameResult:
        """Steps I-III on one camera-frame cloud, then push its candidates into the filter.

        A frame whose box is empty (nothing left after cropping) still advances the filter,
        so old candidates age out.
        """
        t0 = time.perf_counter()
        seg: Segmentation | None
        try:
            seg = self.segment(cloud_camera)
        except BoxEmptyError:
            seg = None
        candidates: list[GraspAffordance] = []
        if seg is not None and seg.n_segments:
            candidates = extract_affordances(
                seg,
                box=self.scene.box,
                extractors=self.config.extractors,
                config=self.config.extractor,
                rng=self._rng,
            )
            if self.config.whole_objects:
                candidates += whole_object_affordances(
                    seg, box=self.scene.box, config=self.config.extractor, first_id=len(candidates)
                )
        self._filter.update(candidates)
        affordances = labels_in_frame(self._filter.clusters(), candidates, seg)
        self._affordances = affordances
        ms = (time.perf_counter() - t0) * 1000.0
        return FrameResult(seg, candidates, affordances, ms)

    def run(self, clouds_camera: Sequence[PointCloud]) -> list[FrameResult]:
        """Process frames in order; the last result holds the final affordances."""
        return [self.process(c) for c in clouds_camera]


def labels_in_frame(
    clusters: Sequence[TemporalCluster],
    candidates: Sequence[GraspAffordance],
    segmentation: Segmentation | None,
    *,
    radius: float = 0.02,
) -> list[GraspAffordance]:
    """The filter's representatives with ``segment`` labels of this frame's segmentation.

    A representative is the medoid of its cluster, often a candidate of an earlier frame, and
    segment labels are per frame (ordered by size, so they can swap between frames of one
    scene). Everything downstream reads a label against the latest segmentation (the policy's
    part heights and failures, the seen obstacles' own segment), so each representative takes
    the label (and ``parts``) of its cluster's member from this frame, or, when this frame did
    not propose it, the most common label among this frame's points within ``radius`` of the
    grasp centre (-1 when there are none; a grasp around a whole object takes every label
    within half its width, plus 1 cm, as its parts).
    """
    reps = [c.representative for c in clusters]
    if segmentation is None:
        return [r.with_(segment=-1, parts=()) for r in reps]
    now = {id(c): c for c in candidates}
    tree: cKDTree | None = None
    out = []
    for cluster, rep in zip(clusters, reps, strict=True):
        mine = next((now[id(m)] for m in cluster.members if id(m) in now), None)
        if mine is not None:
            label, parts = mine.segment, mine.parts
        else:
            if tree is None:
                tree = cKDTree(segmentation.cloud.points) if len(segmentation.cloud) else None
            reach = max(radius, rep.width / 2 + 0.01) if rep.whole else radius
            idx = [] if tree is None else tree.query_ball_point(rep.position, r=reach)
            labels = segmentation.labels[np.asarray(idx, dtype=np.intp)]
            labels = labels[labels >= 0]
            label = int(np.bincount(labels).argmax()) if len(labels) else -1
            parts = tuple(int(k) for k in np.unique(labels)) if rep.whole else ()
        if (label, parts) != (rep.segment, rep.parts):
            rep = rep.with_(segment=label, parts=parts)
        out.append(rep)
    return out
