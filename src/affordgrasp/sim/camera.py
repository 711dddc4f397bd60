"""The head RGB-D camera: colour and metric depth rendered by MuJoCo, Kinect-like depth noise.

MuJoCo cameras look along their -z axis with y up; the project's camera frame is OpenCV's
(x right, y down, z forward), a 180° rotation about x. Depth is distance along the optical axis
(z in the camera frame), in metres; 0 means no return.

Rendering is headless: ``affordgrasp`` chooses EGL or OSMesa before MuJoCo is imported
(``affordgrasp._headless``), and a machine with neither gets an error naming what to install.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import TracebackType

import mujoco
import numpy as np
from numpy.typing import NDArray

from affordgrasp import _headless
from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.io import CameraIntrinsics, PointCloud

# MuJoCo camera axes (-z forward, y up) to OpenCV axes (z forward, y down).
R_MUJOCO_OPENCV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True, kw_only=True)
class DepthNoise:
    """Structured-light depth noise: axial Gaussian growing with range, random and edge dropout.

    Axial sigma(z) = ``sigma_base`` + ``sigma_quadratic`` · (z − ``z_ref``)², m (Kinect-like;
    the same model as shared/tools/frames.py).

    Attributes:
        sigma_base: m.
        sigma_quadratic: m / m².
        z_ref: m.
        dropout: Share of valid pixels that return nothing, at random.
        edge_dropout: Probability that a pixel on a depth edge returns nothing (0 = off).
        edge_threshold: Depth jump to a 4-neighbour that makes a pixel an edge pixel, m.
    """

    sigma_base: float = 0.0012
    sigma_quadratic: float = 0.0019
    z_ref: float = 0.4
    dropout: float = 0.01
    edge_dropout: float = 0.0
    edge_threshold: float = 0.02

    def __post_init__(self) -> None:
        if self.sigma_base < 0 or self.sigma_quadratic < 0 or self.edge_threshold <= 0:
            raise InputError(f"noise sigmas must be >= 0 and edge_threshold > 0, got {self!r}")
        if not (0 <= self.dropout < 1 and 0 <= self.edge_dropout <= 1):
            raise InputError(f"dropout and edge_dropout are probabilities, got {self!r}")

    def sigma(self, depth_m: NDArray[np.floating]) -> NDArray[np.float64]:
        """Axial standard deviation, m, at each depth (same shape as ``depth_m``)."""
        z = np.asarray(depth_m, dtype=np.float64)
        out: NDArray[np.float64] = self.sigma_base + self.sigma_quadratic * (z - self.z_ref) ** 2
        return out

    def apply(self, depth_m: NDArray[np.floating], rng: np.random.Generator) -> NDArray[np.float32]:
        """A noisy copy of a clean depth image (H, W), m; 0 stays 0 (no return)."""
        z = np.asarray(depth_m, dtype=np.float64)
        valid = z > 0
        noisy = z + rng.standard_normal(z.shape) * self.sigma(z)
        drop = rng.random(z.shape) < self.dropout
        if self.edge_dropout > 0:
            drop |= _edges(z, self.edge_threshold) & (rng.random(z.shape) < self.edge_dropout)
        noisy[drop | ~valid] = 0.0
        noisy[noisy < 0] = 0.0
        return noisy.astype(np.float32)


def _edges(z: NDArray[np.float64], threshold: float) -> NDArray[np.bool_]:
    e = np.zeros(z.shape, dtype=bool)
    dv = np.abs(np.diff(z, axis=0)) > threshold
    dh = np.abs(np.diff(z, axis=1)) > threshold
    e[:-1] |= dv
    e[1:] |= dv
    e[:, :-1] |= dh
    e[:, 1:] |= dh
    return e


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    """One RGB-D image pair from the head camera.

    Attributes:
        rgb: (H, W, 3) uint8, or None from a camera that draws no colour (``colour``).
        depth: (H, W) float32, m along the optical axis; 0 = no return.
        intrinsics: Pinhole model, OpenCV convention, pixels.
        T_robot_camera: Camera frame (OpenCV axes) to robot frame.
        time: Simulated time of the capture, s.
    """

    rgb: NDArray[np.uint8] | None
    depth: NDArray[np.float32]
    intrinsics: CameraIntrinsics
    T_robot_camera: SE3
    time: float = 0.0
    meta: dict[str, object] = field(default_factory=dict)

    def to_point_cloud(self, *, frame: str = "camera") -> PointCloud:
        """Every pixel with a return as a point, with its colour (when drawn) and (u, v) pixel.

        Args:
            frame: "camera" (OpenCV axes, as the sensor gives it) or "robot".
        """
        if frame not in ("camera", "robot"):
            raise InputError(f"frame must be 'camera' or 'robot', got {frame!r}")
        it = self.intrinsics
        v, u = np.nonzero(self.depth > 0)
        z = self.depth[v, u].astype(np.float64)
        points = np.stack([(u - it.cx) * z / it.fx, (v - it.cy) * z / it.fy, z], axis=1)
        if frame == "robot":
            points = self.T_robot_camera.apply(points)
        return PointCloud(
            points.astype(np.float32),
            colors=None if self.rgb is None else self.rgb[v, u],
            pixels=np.stack([u, v], axis=1).astype(np.int32),
            frame=frame,
            meta={"time": self.time},
        )


def intrinsics_from_fovy(fovy_deg: float, width: int, height: int) -> CameraIntrinsics:
    """Pinhole intrinsics of a MuJoCo camera: square pixels, principal point at the image centre.

    ``fovy_deg`` is MuJoCo's vertical field of view; the optical axis passes through the centre
    of the image, pixel coordinate ((W − 1) / 2, (H − 1) / 2) with pixel centres at integers.
    """
    if not 0 < fovy_deg < 180:
        raise InputError(f"fovy must be in (0, 180)°, got {fovy_deg}")
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2)
    return CameraIntrinsics(
        width=width, height=height, fx=f, fy=f, cx=(width - 1) / 2, cy=(height - 1) / 2
    )


def T_robot_camera(model: mujoco.MjModel, data: mujoco.MjData, camera: str) -> SE3:
    """Pose of a MuJoCo camera's OpenCV frame in the world (= robot) frame, from ``data``."""
    cid = _camera_id(model, camera)
    R_robot_mujoco = data.cam_xmat[cid].reshape(3, 3)
    return SE3.from_rotation_and_translation(R_robot_mujoco @ R_MUJOCO_OPENCV, data.cam_xpos[cid])


def _camera_id(model: mujoco.MjModel, camera: str) -> int:
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cid < 0:
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
        raise InputError(f"no camera named {camera!r} in the model; cameras: {names}")
    return int(cid)


def _renderer(model: mujoco.MjModel, height: int, width: int, hint: str) -> mujoco.Renderer:
    """A MuJoCo renderer, or a clear error: too large for the model's buffer (with ``hint``), or
    no headless OpenGL on this machine (naming the packages to install)."""
    _headless.require()
    try:
        return mujoco.Renderer(model, height, width)
    except ValueError as e:
        raise InputError(f"cannot render {width}x{height}: {e}; {hint}") from None
    except (mujoco.FatalError, ImportError, RuntimeError) as e:
        raise _headless.HeadlessGLError(
            f"MuJoCo cannot open a headless OpenGL context ({e}); install Debian's "
            f"{_headless.DEBIAN_PACKAGES['egl']} (EGL) or {_headless.DEBIAN_PACKAGES['osmesa']} "
            "(OSMesa)"
        ) from None


class RGBDCamera:
    """Renders colour, metric depth and segmentation from one camera of a MuJoCo model.

    Args:
        model: Compiled model; its offscreen buffer must be at least ``width`` × ``height``.
        camera: Camera name.
        width, height: Image size, pixels (640 × 480 like a Kinect or Asus Xtion).
        noise: Depth noise model, or None for clean depth.
        depth_range: Returns outside (near, far), m, are 0 (no return), like a real sensor.
        shadows: Draw the cell light's shadows in the colour image. Off by default: on the
            software GL of these machines the shadow pass makes a colour image 3x slower (200
            against 60 ms at 640 x 480), and depth, all that perception measures, is the same
            either way. ``render_overview`` keeps them for pictures.
        colour: Draw the colour image. Perception measures depth only, and on software GL
            the colour pass takes most of a frame's rendering (docs/results.md); a camera
            whose colour nobody looks at may skip it, and its frames carry ``rgb`` None.

    A scene that has not moved since the last render (no body moved by more than ``STILL``,
    0.1 mm, nor turned by more than about 0.2 mrad: far below a pixel's footprint and the depth
    noise) is not rendered again: the clean image would be the same, and each frame still
    draws its own noise.
    """

    STILL = 1e-4

    def __init__(
        self,
        model: mujoco.MjModel,
        camera: str = "head_camera",
        *,
        width: int = 640,
        height: int = 480,
        noise: DepthNoise | None = None,
        depth_range: tuple[float, float] = (0.35, 4.5),
        shadows: bool = False,
        colour: bool = True,
    ) -> None:
        self.model = model
        self.shadows = bool(shadows)
        self.colour = bool(colour)
        self.camera = camera
        self._cid = _camera_id(model, camera)
        if np.any(model.cam_sensorsize[self._cid] > 0):
            raise InputError(
                f"camera {camera!r} is defined by sensorsize/focal; define it by fovy instead"
            )
        self.noise = DepthNoise() if noise is None else noise
        near, far = depth_range
        if not 0 <= near < far:
            raise InputError(f"depth_range must be 0 <= near < far, got {depth_range}")
        self.depth_range = (float(near), float(far))
        self.intrinsics = intrinsics_from_fovy(float(model.cam_fovy[self._cid]), width, height)
        self._renderer = _renderer(model, height, width, "raise visual.global offwidth/offheight")
        self._last: (
            tuple[NDArray[np.float64], NDArray[np.uint8] | None, NDArray[np.float32]] | None
        ) = None

    def T_robot_camera(self, data: mujoco.MjData) -> SE3:
        """Camera frame (OpenCV axes) to robot frame, from the camera's pose in ``data``."""
        return T_robot_camera(self.model, data, self.camera)

    def render(self, data: mujoco.MjData) -> tuple[NDArray[np.uint8] | None, NDArray[np.float32]]:
        """Clean colour (H, W, 3) uint8 (None without ``colour``) and depth (H, W) float32, m,
        0 outside ``depth_range``."""
        state = np.concatenate([data.xpos.ravel(), data.xquat.ravel()])
        last = self._last
        if (
            last is not None
            and last[0].shape == state.shape
            and float(np.max(np.abs(last[0] - state), initial=0.0)) <= self.STILL
        ):
            return (None if last[1] is None else last[1].copy()), last[2].copy()
        rgb, depth = self._render(data)
        self._last = (state, None if rgb is None else rgb.copy(), depth.copy())
        return rgb, depth

    def _render(self, data: mujoco.MjData) -> tuple[NDArray[np.uint8] | None, NDArray[np.float32]]:
        r = self._renderer
        rgb = None
        if self.colour:
            self._update_scene(data)
            rgb = np.array(r.render(), dtype=np.uint8)
        r.enable_depth_rendering()
        try:
            self._update_scene(data)
            depth = np.array(r.render(), dtype=np.float32)
        finally:
            r.disable_depth_rendering()
        near, far = self.depth_range
        depth[(depth < near) | (depth > far) | ~np.isfinite(depth)] = 0.0
        return rgb, depth

    def _update_scene(self, data: mujoco.MjData) -> None:
        self._renderer.update_scene(data, camera=self.camera)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows

    def render_segmentation(self, data: mujoco.MjData) -> NDArray[np.int32]:
        """(H, W) int32 geom id seen at each pixel, −1 where no geom is seen."""
        r = self._renderer
        r.enable_segmentation_rendering()
        try:
            r.update_scene(data, camera=self.camera)
            seg = np.array(r.render())
        finally:
            r.disable_segmentation_rendering()
        ids = seg[..., 0].astype(np.int32)
        ids[seg[..., 1] != int(mujoco.mjtObj.mjOBJ_GEOM)] = -1
        return ids

    def capture(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> RGBDFrame:
        """One frame; depth is noisy when ``rng`` is given, clean otherwise."""
        return self.capture_many(data, 1, rng)[0]

    def capture_many(
        self, data: mujoco.MjData, n: int, rng: np.random.Generator | None = None
    ) -> list[RGBDFrame]:
        """``n`` frames of a scene that stays still between them: one render, ``n`` noise draws."""
        if n < 1:
            raise InputError(f"need at least one frame, got {n}")
        rgb, depth = self.render(data)
        T = self.T_robot_camera(data)
        frames = []
        for _ in range(n):
            d = depth if rng is None else self.noise.apply(depth, rng)
            frames.append(
                RGBDFrame(rgb, d, self.intrinsics, T, float(data.time), {"noisy": rng is not None})
            )
        return frames

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> RGBDCamera:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        it = self.intrinsics
        return f"RGBDCamera({self.camera!r}, {it.width}x{it.height}, fx={it.fx:.1f}, {self.noise})"


def render_overview(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    *,
    width: int = 960,
    height: int = 720,
    lookat: tuple[float, float, float] = (0.35, -0.25, 0.95),
    distance: float = 2.6,
    azimuth: float = 120.0,
    elevation: float = -30.0,
) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 picture of the cell from a free camera (``lookat`` in m, angles in °)."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance = distance
    cam.azimuth = azimuth
    cam.elevation = elevation
    renderer = _renderer(model, height, width, "render the overview smaller")
    try:
        renderer.update_scene(data, camera=cam)
        return np.array(renderer.render(), dtype=np.uint8)
    finally:
        renderer.close()
