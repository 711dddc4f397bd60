"""The robot's self filter removes its own hands from the camera's cloud."""

from __future__ import annotations

import numpy as np
import pytest

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.io import PointCloud
from affordgrasp.perception import self_filter


def test_points_inside_the_hand_spheres_are_dropped_and_the_rest_kept() -> None:
    """Points within a sphere (robot frame) go, points outside stay, with their pixels."""
    T_robot_camera = SE3.from_rotation_and_translation(
        np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]]), [0.0, 0.0, 1.5]
    )
    rng = np.random.default_rng(0)
    points_robot = rng.uniform([0.3, -0.3, 0.8], [0.9, 0.3, 1.2], (5000, 3))
    points_camera = T_robot_camera.inverse().apply(points_robot)
    pixels = np.arange(10000, dtype=np.int32).reshape(5000, 2)
    cloud = PointCloud(points_camera.astype(np.float32), pixels=pixels)
    spheres = np.array([[0.5, 0.2, 1.1, 0.08], [0.7, -0.2, 1.0, 0.05]])
    out = self_filter(cloud, T_robot_camera, spheres)
    inside = (
        np.linalg.norm(points_robot[:, None] - spheres[None, :, :3], axis=2) <= spheres[:, 3]
    ).any(1)
    assert len(out) == int((~inside).sum()) < len(cloud)
    back = T_robot_camera.apply(out.points)
    assert (
        np.linalg.norm(back[:, None] - spheres[None, :, :3], axis=2) > spheres[:, 3] - 1e-4
    ).all()
    assert out.pixels is not None and set(map(tuple, out.pixels)) <= set(map(tuple, pixels))


def test_bad_spheres_are_refused() -> None:
    """NaN centres or negative radii raise InputError."""
    cloud = PointCloud(np.tile(np.float32([0, 0, 1]), (3, 1)))
    with pytest.raises(InputError):
        self_filter(cloud, SE3.identity(), [[np.nan, 0, 0, 0.1]])
    with pytest.raises(InputError):
        self_filter(cloud, SE3.identity(), [[0, 0, 0, -0.1]])


def test_the_pixel_preselection_drops_exactly_the_same_points() -> None:
    """With the camera's intrinsics the filter tests each sphere only against the points under
    its image footprint, and keeps exactly what the full test keeps, also for spheres off the
    optical axis near the image border, close to the camera, partly outside the image, or
    behind the camera."""
    from affordgrasp.io import CameraIntrinsics

    K = CameraIntrinsics(640, 480, 433.0, 433.0, 319.5, 239.5)
    rng = np.random.default_rng(3)
    flat = rng.choice(640 * 480, 60000, replace=False)  # one point per pixel, as a depth image
    u, v = flat % 640, flat // 640
    z = rng.uniform(0.3, 2.0, 60000)
    points = np.column_stack([(u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z])
    pixels = np.column_stack([u, v]).astype(np.int32)
    cloud = PointCloud(points.astype(np.float32), pixels=pixels)
    T = SE3.from_rotation_and_translation(
        np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]]), [0.0, 0.0, 1.5]
    )
    spheres_camera = np.array(
        [[0.0, 0.0, 1.0, 0.1], [0.65, 0.45, 1.0, 0.12], [-0.7, 0.5, 1.2, 0.2],
         [0.05, 0.0, 0.35, 0.1], [1.2, 0.0, 1.0, 0.3], [0.0, 0.0, -0.5, 0.3]]
    )  # fmt: skip
    spheres = np.column_stack([T.apply(spheres_camera[:, :3]), spheres_camera[:, 3]])
    full = self_filter(cloud, T, spheres)
    fast = self_filter(cloud, T, spheres, intrinsics=K)
    # The footprint path itself ran (it falls back to the full test only on unusable pixels).
    from affordgrasp.perception._self_filter import _inside_by_pixels

    centres = T.inverse().apply(spheres[:, :3])
    inside = _inside_by_pixels(cloud.points, pixels, centres, spheres[:, 3], K)
    assert inside is not None and int(inside.sum()) == len(cloud) - len(full)
    assert len(full) < len(cloud) - 1000
    assert np.array_equal(full.points, fast.points)
    assert full.pixels is not None and fast.pixels is not None
    assert np.array_equal(full.pixels, fast.pixels)
    # Pixels that cannot be trusted (two points on one pixel) fall back to the full test.
    shared = PointCloud(cloud.points, pixels=np.zeros_like(pixels))
    assert np.array_equal(self_filter(shared, T, spheres, intrinsics=K).points, full.points)
