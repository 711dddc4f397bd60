"""affordgrasp: affordance-based grasping of unknown objects from cluttered boxes.

The layout follows Fig. 3 of Pohl, Hitzler et al.: ``perception`` (I), ``affordances`` (II, III),
``selection`` (IV, V), ``execution`` (VI), plus the simulated work cell ``sim``.
"""

from affordgrasp.affordances import GraspAffordance
from affordgrasp.errors import (
    AffordgraspError,
    BoxEmptyError,
    EmptyCloudError,
    InputError,
    PointCloudFileError,
    SceneFileError,
)
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.io import CameraIntrinsics, PointCloud, SceneSpec, load_scene

__version__ = "0.1.0"

__all__ = [
    "SE3",
    "AffordgraspError",
    "BoxEmptyError",
    "BoxSpec",
    "CameraIntrinsics",
    "EmptyCloudError",
    "GraspAffordance",
    "InputError",
    "PointCloud",
    "PointCloudFileError",
    "SceneFileError",
    "SceneSpec",
    "load_scene",
]
