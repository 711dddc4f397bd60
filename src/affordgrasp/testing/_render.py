from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.io import CameraIntrinsics, PointCloud
from affordgrasp.testing._primitives import Primitive


@dataclass(frozen=True)
class RenderedFrame:
    """One synthetic RGB-D image with the ground truth behind each pixel.

    Attributes:
        depth: (H, W) float32, m, camera z (not ray length); 0 where nothing was hit.
        rgb: (H, W, 3) uint8, flat colours shaded by the angle to the camera; black where empty.
        labels: (H, W) int32, index into the rendered primitive list, -1 where nothing was hit.
        normals_camera: (H, W, 3) float32 unit surface normals in the camera frame, turned towards
            the camera; zero where nothing was hit.
    """

    depth: NDArray[np.float32]
    rgb: NDArray[np.uint8]
    labels: NDArray[np.int32]
    normals_camera: NDArray[np.float32]

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) in pixels."""
        return (int(self.depth.shape[0]), int(self.depth.shape[1]))

    def with_depth(self, depth: NDArray[np.floating]) -> RenderedFrame:
        """A copy with another depth image (H, W), m, e.g. a noisy one from :func:`kinect_noise`.

        Pixels whose new depth is 0 lose their label (-1) and normal; colours are kept.
        """
        z = np.asarray(depth, dtype=np.float32)
        if z.shape != self.depth.shape:
            raise InputError(f"depth must have the frame's shape {self.depth.shape}, got {z.shape}")
        gone = ~(z > 0)
        labels = np.where(gone, -1, self.labels).astype(np.int32)
        normals = self.normals_camera.copy()
        normals[gone] = 0.0
        return RenderedFrame(
            depth=np.where(gone, 0.0, z).astype(np.float32),
            rgb=self.rgb,
            labels=labels,
            normals_camera=normals,
        )


def head_camera(
    look_at: ArrayLike,
    *,
    distance: float = 1.0,
    elevation_deg: float = 55.0,
    azimuth_deg: float = 0.0,
    width: int = 640,
    height: int = 480,
    hfov_deg: float = 73.0,
) -> tuple[CameraIntrinsics, SE3]:
    """A head camera looking at ``look_at`` from above and behind, like ARMAR-6's.

    Args:
        look_at: Point the optical axis passes through, (3,), m, robot frame (z up).
        distance: Distance from the camera centre to ``look_at``, m.
        elevation_deg: Angle of the optical axis below the horizontal, degrees, in (0, 90].
        azimuth_deg: Direction the camera looks in, degrees about the robot's z axis; 0 looks
            along +x (the camera sits at smaller x than ``look_at``).
        width: Image width, pixels.
        height: Image height, pixels.
        hfov_deg: Horizontal field of view, degrees (73 like the dev scenes' camera).

    Returns:
        Pinhole intrinsics (square pixels, principal point at the image centre) and
        ``T_robot_camera`` with OpenCV camera axes (x right, y down, z forward).
    """
    target = np.asarray(look_at, dtype=np.float64).reshape(-1)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise InputError(f"look_at needs 3 finite numbers (m, robot frame), got {look_at!r}")
    if not 0 < elevation_deg <= 90:
        raise InputError(f"elevation_deg must be in (0, 90], got {elevation_deg}")
    if not 1 <= hfov_deg < 180:
        raise InputError(f"hfov_deg must be in [1, 180), got {hfov_deg}")
    if not distance > 0:
        raise InputError(f"distance must be positive (m), got {distance}")
    el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)])
    # At 90 degrees the horizontal heading still fixes "right", so it is taken from the azimuth.
    right = np.array([np.sin(az), -np.cos(az), 0.0])
    down = np.cross(forward, right)
    R_robot_camera = np.stack([right, down, forward], axis=1)
    T_robot_camera = SE3.from_rotation_and_translation(R_robot_camera, target - distance * forward)
    fx = (width / 2) / np.tan(np.radians(hfov_deg) / 2)
    intrinsics = CameraIntrinsics(
        width=int(width),
        height=int(height),
        fx=float(fx),
        fy=float(fx),
        cx=(width - 1) / 2,
        cy=(height - 1) / 2,
    )
    return intrinsics, T_robot_camera


def _camera_rays(intrinsics: CameraIntrinsics) -> NDArray[np.float64]:
    """(H, W, 3) ray directions through pixel centres, camera frame, scaled to unit z."""
    u = (np.arange(intrinsics.width) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(intrinsics.height) - intrinsics.cy) / intrinsics.fy
    rays = np.ones((intrinsics.height, intrinsics.width, 3))
    rays[:, :, 0] = u[None, :]
    rays[:, :, 1] = v[:, None]
    return rays


def _pixel_rect(
    primitive: Primitive, intrinsics: CameraIntrinsics, T_camera_robot: SE3
) -> tuple[int, int, int, int] | None:
    """(v0, v1, u0, u1) image rectangle that holds the primitive, or None if it is off-screen."""
    W, H = intrinsics.width, intrinsics.height
    corners = primitive.corners_robot()
    if corners is None:
        return (0, H, 0, W)
    c = T_camera_robot.apply(corners)
    if np.any(c[:, 2] <= 1e-6):  # partly behind the camera: no cheap bound, test every pixel
        return (0, H, 0, W)
    uv = intrinsics.project(c)
    u0 = max(int(np.floor(uv[:, 0].min())) - 1, 0)
    u1 = min(int(np.ceil(uv[:, 0].max())) + 2, W)
    v0 = max(int(np.floor(uv[:, 1].min())) - 1, 0)
    v1 = min(int(np.ceil(uv[:, 1].max())) + 2, H)
    if u0 >= u1 or v0 >= v1:
        return None
    return (v0, v1, u0, u1)


def render(
    primitives: Sequence[Primitive],
    intrinsics: CameraIntrinsics,
    T_robot_camera: SE3,
    *,
    max_depth: float = 10.0,
    ambient: float = 0.35,
) -> RenderedFrame:
    """Ray-cast depth, colour, labels and normals of ``primitives`` seen by a pinhole camera.

    Exact for the analytic shapes: the depth at a pixel is the camera z of the first surface
    the ray through the pixel centre meets.

    Args:
        primitives: Shapes in the robot frame; a pixel's label is the index of its shape here.
        intrinsics: Pinhole model; sets the image size.
        T_robot_camera: Camera pose, OpenCV axes (x right, y down, z forward).
        max_depth: Returns farther than this (m) are dropped, as a sensor's range ends.
        ambient: Brightness of surfaces seen edge-on, in [0, 1]; faces seen head-on get 1.

    Returns:
        The rendered frame, (H, W) images.
    """
    if not 0 <= ambient <= 1:
        raise InputError(f"ambient must be in [0, 1], got {ambient}")
    for i, prim in enumerate(primitives):
        if not isinstance(prim, Primitive):
            raise InputError(f"primitive {i} is a {type(prim).__name__}, not a Primitive")
    H, W = intrinsics.height, intrinsics.width
    R_robot_camera = T_robot_camera.rotation()
    origin_robot = T_robot_camera.translation
    T_camera_robot = T_robot_camera.inverse()
    rays_camera = _camera_rays(intrinsics)
    rays_robot = rays_camera @ R_robot_camera.T
    best_t = np.full((H, W), np.inf)
    labels = np.full((H, W), -1, dtype=np.int32)
    normals_robot = np.zeros((H, W, 3))
    for i, prim in enumerate(primitives):
        rect = _pixel_rect(prim, intrinsics, T_camera_robot)
        if rect is None:
            continue
        v0, v1, u0, u1 = rect
        sub = rays_robot[v0:v1, u0:u1]
        t, n = prim.intersect(origin_robot, sub.reshape(-1, 3))
        t = t.reshape(sub.shape[:2])
        best = best_t[v0:v1, u0:u1]  # views: assignments below write into the full images
        closer = t < best
        best[closer] = t[closer]
        labels[v0:v1, u0:u1][closer] = i
        normals_robot[v0:v1, u0:u1][closer] = n.reshape(sub.shape)[closer]
    hit = np.isfinite(best_t) & (best_t <= max_depth)
    labels[~hit] = -1
    depth = np.where(hit, best_t, 0.0).astype(np.float32)
    normals_camera = normals_robot @ R_robot_camera
    facing = np.einsum("hwk,hwk->hw", normals_camera, rays_camera)
    normals_camera *= np.where(facing > 0, -1.0, 1.0)[:, :, None]
    normals_camera[~hit] = 0.0
    cos = np.abs(facing) / np.linalg.norm(rays_camera, axis=2)
    palette = np.array([p.color for p in primitives] + [(0, 0, 0)], dtype=np.float64)
    shade = np.where(hit, ambient + (1 - ambient) * cos, 0.0)
    rgb = np.clip(palette[labels] * shade[:, :, None] + 0.5, 0, 255).astype(np.uint8)
    return RenderedFrame(
        depth=depth, rgb=rgb, labels=labels, normals_camera=normals_camera.astype(np.float32)
    )


def kinect_sigma(depth: ArrayLike) -> NDArray[np.float64]:
    """Axial noise standard deviation, m, of a Kinect-like sensor at depth ``depth`` (m)."""
    z = np.asarray(depth, dtype=np.float64)
    out: NDArray[np.float64] = 0.0012 + 0.0019 * (z - 0.4) ** 2
    return out


def kinect_noise(
    depth: NDArray[np.floating], rng: np.random.Generator, *, dropout: float = 0.01
) -> NDArray[np.float32]:
    """A noisy copy of a depth image, like a Kinect's (and like /work/shared/tools/frames.py).

    Args:
        depth: (H, W) depth, m; 0 means no return and stays 0.
        rng: Source of the noise.
        dropout: Fraction of pixels that lose their return (set to 0), in [0, 1].

    Returns:
        (H, W) float32 depth, m, with Gaussian axial noise of sigma ``kinect_sigma(z)``.
    """
    if not 0 <= dropout <= 1:
        raise InputError(f"dropout must be a fraction in [0, 1], got {dropout}")
    z = np.asarray(depth, dtype=np.float64)
    noisy = z + rng.normal(0.0, 1.0, z.shape) * kinect_sigma(z)
    noisy[rng.random(z.shape) < dropout] = 0.0
    noisy[z <= 0] = 0.0
    return np.maximum(noisy, 0.0).astype(np.float32)


def frame_to_cloud(frame: RenderedFrame, intrinsics: CameraIntrinsics) -> PointCloud:
    """The frame's points in the camera frame, with colours and pixels; empty pixels dropped.

    Row-major pixel order. Ground truth per point: ``labels_at(frame, cloud.pixels)``.
    """
    H, W = frame.shape
    if (intrinsics.height, intrinsics.width) != (H, W):
        raise InputError(
            f"frame is {W}x{H} pixels but intrinsics are {intrinsics.width}x{intrinsics.height}"
        )
    v, u = np.nonzero(frame.depth > 0)
    z = frame.depth[v, u].astype(np.float64)
    points = np.stack(
        [(u - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z],
        axis=1,
    )
    return PointCloud(
        points=points.astype(np.float32),
        colors=frame.rgb[v, u],
        pixels=np.stack([u, v], axis=1).astype(np.int32),
        frame="camera",
    )


def labels_at(frame: RenderedFrame, pixels: NDArray[np.integer]) -> NDArray[np.int32]:
    """(N,) primitive index seen at each (u, v) pixel of ``pixels`` (N, 2), -1 for none."""
    px = np.asarray(pixels)
    out: NDArray[np.int32] = frame.labels[px[:, 1], px[:, 0]].astype(np.int32)
    return out
