"""Step I: into the robot frame, crop to the box, remove outliers, segment."""

from affordgrasp.perception._graph import RadiusGraph
from affordgrasp.perception._pipeline import segment_frame
from affordgrasp.perception._preprocess import (
    PreprocessConfig,
    crop_to_box,
    preprocess,
    radius_outlier_mask,
    statistical_outlier_mask,
    voxel_downsample,
)
from affordgrasp.perception._segment import SegmentationConfig, estimate_normals, segment
from affordgrasp.perception._self_filter import self_filter
from affordgrasp.perception._types import Segmentation

__all__ = [
    "PreprocessConfig",
    "RadiusGraph",
    "Segmentation",
    "SegmentationConfig",
    "crop_to_box",
    "estimate_normals",
    "preprocess",
    "radius_outlier_mask",
    "segment",
    "segment_frame",
    "self_filter",
    "statistical_outlier_mask",
    "voxel_downsample",
]
