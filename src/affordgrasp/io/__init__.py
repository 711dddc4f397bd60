"""Real data in: point clouds (PLY, PCD, NPZ), depth images, and scene descriptions."""

from affordgrasp.io._readers import (
    load_cloud,
    lzf_decompress,
    read_depth_png,
    read_npz,
    read_pcd,
    read_ply,
)
from affordgrasp.io._scene import SceneSpec, load_scene, save_scene, scene_from_dict
from affordgrasp.io._types import CameraIntrinsics, PointCloud
from affordgrasp.io._writers import (
    save_cloud,
    write_depth_png,
    write_npz,
    write_pcd,
    write_ply,
)

__all__ = [
    "CameraIntrinsics",
    "PointCloud",
    "SceneSpec",
    "load_cloud",
    "load_scene",
    "lzf_decompress",
    "read_depth_png",
    "read_npz",
    "read_pcd",
    "read_ply",
    "save_cloud",
    "save_scene",
    "scene_from_dict",
    "write_depth_png",
    "write_npz",
    "write_pcd",
    "write_ply",
]
