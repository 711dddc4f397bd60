"""Step I: into the robot frame, crop to the box, remove outliers, segment."""

from affordgrasp.perception._types import Segmentation

__all__ = ["Segmentation"]
