"""Real data in: point clouds (PLY, PCD, NPZ), depth images, and scene descriptions."""

from affordgrasp.io._scene import SceneSpec, load_scene, save_scene, scene_from_dict
from affordgrasp.io._types import CameraIntrinsics, PointCloud

__all__ = [
    "CameraIntrinsics",
    "PointCloud",
    "SceneSpec",
    "load_scene",
    "save_scene",
    "scene_from_dict",
]
