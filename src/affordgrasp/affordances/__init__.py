"""Steps II and III: grasp affordances from segments or from a line on the image, and the
temporal filter over the last frames."""

from affordgrasp.affordances._candidates import closing_from_principal_axes
from affordgrasp.affordances._config import ExtractorConfig
from affordgrasp.affordances._extractors import (
    AffordanceExtractor,
    ExtractorFactory,
    OobbExtractor,
    PcaExtractor,
    extract_affordances,
    extractor_names,
    get_extractor,
    register_extractor,
)
from affordgrasp.affordances._geometry import (
    OrientedBox,
    PrincipalAxes,
    oriented_bounding_box,
    oriented_bounding_box_pca,
    oriented_bounding_boxes,
    pca,
)
from affordgrasp.affordances._labels import FeasibilityLabels
from affordgrasp.affordances._manual import manual_affordance, points_under_line
from affordgrasp.affordances._pull import PullAffordance, PullConfig, pull_affordances
from affordgrasp.affordances._temporal import (
    TemporalCluster,
    TemporalFilter,
    TemporalFilterConfig,
)
from affordgrasp.affordances._types import AffordanceSource, GraspAffordance, grasp_frame
from affordgrasp.affordances._whole import whole_object_affordances

__all__ = [
    "AffordanceExtractor",
    "AffordanceSource",
    "ExtractorConfig",
    "ExtractorFactory",
    "FeasibilityLabels",
    "GraspAffordance",
    "OobbExtractor",
    "OrientedBox",
    "PcaExtractor",
    "PrincipalAxes",
    "PullAffordance",
    "PullConfig",
    "TemporalCluster",
    "TemporalFilter",
    "TemporalFilterConfig",
    "closing_from_principal_axes",
    "extract_affordances",
    "extractor_names",
    "get_extractor",
    "grasp_frame",
    "manual_affordance",
    "oriented_bounding_box",
    "oriented_bounding_box_pca",
    "oriented_bounding_boxes",
    "pca",
    "points_under_line",
    "pull_affordances",
    "register_extractor",
    "whole_object_affordances",
]
