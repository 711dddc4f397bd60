from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.io import CameraIntrinsics, PointCloud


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
    candidates: NDArray[np.intp] | None = None
    if intrinsics is not None and cloud_camera.pixels is not None:
        candidates = _pixel_candidates(cloud_camera.pixels, centres, radii, intrinsics)
    keep = np.ones(len(p), dtype=bool)
    sub = p if candidates is None else p[candidates]
    inside = np.zeros(len(sub), dtype=bool)
    c32, r2 = centres.astype(np.float32), (radii * radii).astype(np.float32)
    for c, rr in zip(c32, r2, strict=True):
        d = sub - c
        inside |= np.einsum("ij,ij->i", d, d) <= rr
    if candidates is None:
        keep = ~inside
    else:
        keep[candidates[inside]] = False
    return cloud_camera.select(keep)


def _pixel_candidates(
    pixels: NDArray[np.int32],
    centres_camera: NDArray[np.float64],
    radii: NDArray[np.float64],
    intrinsics: CameraIntrinsics,
) -> NDArray[np.intp]:
    """Indices of the points whose pixel lies in the image square around some sphere.

    A point within r of a centre (x, y, z) projects at most f r (1 + |x| / z) / (z - r) pixels
    (along u; likewise along v) from the centre's projection; a sphere that reaches the camera
    plane covers the whole image.
    """
    w, h = intrinsics.width, intrinsics.height
    mask = np.zeros((h, w), dtype=bool)
    for c, r in zip(centres_camera, radii, strict=True):
        near = c[2] - r
        if near <= 1e-3:
            mask[:] = True
            break
        u = intrinsics.fx * c[0] / c[2] + intrinsics.cx
        v = intrinsics.fy * c[1] / c[2] + intrinsics.cy
        ru = intrinsics.fx * r * (1 + abs(c[0]) / c[2]) / near + 1
        rv = intrinsics.fy * r * (1 + abs(c[1]) / c[2]) / near + 1
        u0, u1 = int(max(np.floor(u - ru), 0)), int(min(np.ceil(u + ru), w - 1))
        v0, v1 = int(max(np.floor(v - rv), 0)), int(min(np.ceil(v + rv), h - 1))
        if u0 <= u1 and v0 <= v1:
            mask[v0 : v1 + 1, u0 : u1 + 1] = True
    uv = pixels.astype(np.intp)
    valid = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    hit = np.zeros(len(uv), dtype=bool)
    hit[valid] = mask[uv[valid, 1], uv[valid, 0]]
    # Points without a valid pixel cannot be placed in the image: test them all.
    result: NDArray[np.intp] = np.flatnonzero(hit | ~valid)
    return result
