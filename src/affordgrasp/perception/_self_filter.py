from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.io import PointCloud


def self_filter(
    cloud_camera: PointCloud, T_robot_camera: SE3, spheres_robot: ArrayLike
) -> PointCloud:
    """Drop the points that lie on the robot itself, from its own kinematics.

    A real robot's camera sees its hands; the robot knows where they are (forward kinematics)
    and removes those points before segmenting, as ROS's robot self filter does. The robot's
    links are covered by spheres.

    Args:
        cloud_camera: Cloud in the camera frame, m.
        T_robot_camera: Camera pose, robot frame.
        spheres_robot: (K, 4) sphere centres (robot frame, m) and radii (m).

    Returns:
        The cloud without the points inside any sphere.
    """
    s = np.asarray(spheres_robot, dtype=np.float64).reshape(-1, 4)
    if not np.all(np.isfinite(s)) or np.any(s[:, 3] < 0):
        raise InputError("self-filter spheres need finite centres and non-negative radii")
    if not len(s) or not len(cloud_camera):
        return cloud_camera
    # Spheres into the camera frame: one transform of K centres instead of N points.
    centres_camera = T_robot_camera.inverse().apply(s[:, :3]).astype(np.float32)
    p = cloud_camera.points
    keep = np.ones(len(p), dtype=bool)
    for c, r in zip(centres_camera, s[:, 3].astype(np.float32), strict=True):
        d = p - c
        keep &= np.einsum("ij,ij->i", d, d) > r * r
    return cloud_camera.select(keep)
