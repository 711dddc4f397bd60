"""Steps II and III: grasp affordances from segments or from a line on the image, and the
temporal filter over the last frames."""

from affordgrasp.affordances._types import AffordanceSource, GraspAffordance, grasp_frame

__all__ = ["AffordanceSource", "GraspAffordance", "grasp_frame"]
