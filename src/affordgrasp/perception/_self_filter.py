from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.io import CameraIntrinsics, PointCloud
from affordgrasp.perception._kernels import inside_spheres_by_window


def self_filter(
    cloud_camera: PointCloud,
    T_robot_camera: SE3,
    spheres_robot: ArrayLike,
    *,
    intrinsics: CameraIntrinsics | None = None,
) -> PointCloud:
    """Drop the points that lie on the robot itself, from its own kinematics.

    A real robot's camera sees its arms and hands; the robot knows where they are (forward
    kinematics of its self-model, e.g. ``ArmKinematics.body_spheres``) and removes those points
    before segmenting, as ROS's robot self filter does. The robot's links are covered by
    spheres.

    With ``intrinsics`` and a cloud that keeps its pixels (a depth image's cloud), only the
    points whose pixel falls inside a sphere's image footprint are tested: the spheres cover a
    small part of the image, so a frame costs one gather instead of a pass per sphere.

    Args:
        cloud_camera: Cloud in the camera frame, m.
        T_robot_camera: Camera pose, robot frame.
        spheres_robot: (K, 4) sphere centres (robot frame, m) and radii (m).
        intrinsics: The camera's intrinsics, for the pixel pre-selection (optional).

    Returns:
        The cloud without the points inside any sphere.
    """
    s = np.asarray(spheres_robot, dtype=np.float64).reshape(-1, 4)
    if not np.all(np.isfinite(s)) or np.any(s[:, 3] < 0):
        raise InputError("self-filter spheres need finite centres and non-negative radii")
    if not len(s) or not len(cloud_camera):
        return cloud_camera
    # Spheres into the camera frame: one transform of K centres instead of N points.
    centres = T_robot_camera.inverse().apply(s[:, :3])
    radii = s[:, 3]
    p = cloud_camera.points
    c32, r2 = centres.astype(np.float32), (radii * radii).astype(np.float32)
    if intrinsics is not None and cloud_camera.pixels is not None:
        inside = _inside_by_pixels(p, cloud_camera.pixels, centres, radii, intrinsics)
        if inside is not None:
            return cloud_camera.select(~inside)
    inside = np.zeros(len(p), dtype=bool)
    for c, rr in zip(c32, r2, strict=True):
        d = p - c
        inside |= np.einsum("ij,ij->i", d, d) <= rr
    return cloud_camera.select(~inside)


def _inside_by_pixels(
    points: NDArray[np.float32],
    pixels: NDArray[np.int32],
    centres_camera: NDArray[np.float64],
    radii: NDArray[np.float64],
    intrinsics: CameraIntrinsics,
) -> NDArray[np.bool_] | None:
    """(N,) points inside some sphere, testing each sphere only against the points whose
    pixel lies in the image square around it; None when the pixels cannot be used (a pixel
    outside the image or shared by two points), so the caller tests every point.

    A point within r of a centre (x, y, z) projects at most f r (1 + |x| / z) / (z - r) pixels
    (along u; likewise along v) from the centre's projection; a sphere that reaches the camera
    plane may cover any pixel, one wholly behind it none.
    """
    w, h = intrinsics.width, intrinsics.height
    u, v = pixels[:, 0].astype(np.intp), pixels[:, 1].astype(np.intp)
    if len(u) and (u.min() < 0 or v.min() < 0 or u.max() >= w or v.max() >= h):
        return None
    index = np.full((h, w), -1, dtype=np.intp)
    index[v, u] = np.arange(len(points))
    if np.count_nonzero(index >= 0) != len(points):
        return None
    windows = np.full((len(radii), 4), (1, 0, 0, 0), dtype=np.int64)  # u0 > u1: skipped
    for k, (c, r) in enumerate(zip(centres_camera, radii, strict=True)):
        if c[2] + r <= 0:
            continue  # wholly behind the camera: it hides nothing
        near = c[2] - r
        if near <= 1e-3:
            windows[k] = (0, w - 1, 0, h - 1)
            continue
        uc = intrinsics.fx * c[0] / c[2] + intrinsics.cx
        vc = intrinsics.fy * c[1] / c[2] + intrinsics.cy
        ru = intrinsics.fx * r * (1 + abs(c[0]) / c[2]) / near + 1
        rv = intrinsics.fy * r * (1 + abs(c[1]) / c[2]) / near + 1
        windows[k] = (
            max(np.floor(uc - ru), 0),
            min(np.ceil(uc + ru), w - 1),
            max(np.floor(vc - rv), 0),
            min(np.ceil(vc + rv), h - 1),
        )
    return inside_spheres_by_window(
        np.ascontiguousarray(points, dtype=np.float32),
        index,
        np.ascontiguousarray(centres_camera, dtype=np.float64),
        np.ascontiguousarray(radii, dtype=np.float64),
        windows,
    )
