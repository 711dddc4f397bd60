"""Step VI: executing a selected grasp and placing the object, always abortable."""

from affordgrasp.execution._vmp import VMP, VMPConfig

__all__ = ["VMP", "VMPConfig"]
