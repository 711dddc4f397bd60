from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from affordgrasp.errors import InputError


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics, OpenCV convention (x right, y down, z forward), pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        vals = (self.width, self.height, self.fx, self.fy, self.cx, self.cy)
        if not all(np.isfinite(v) for v in vals):
            raise InputError(f"intrinsics must be finite, got {vals}")
        if self.width <= 0 or self.height <= 0 or self.fx <= 0 or self.fy <= 0:
            raise InputError(f"intrinsics need positive width, height, fx, fy, got {vals}")

    def project(self, points_camera: NDArray[np.floating]) -> NDArray[np.float64]:
        """Pixel coordinates (N, 2) as (u, v) of points (N, 3) in the camera frame, m."""
        p = np.asarray(points_camera, dtype=np.float64)
        z = np.where(p[:, 2] > 1e-9, p[:, 2], np.nan)
        return np.stack([self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy], axis=1)

    def to_dict(self) -> dict[str, float]:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
        }


@dataclass(frozen=True)
class PointCloud:
    """A point cloud in one frame; only valid points (finite, non-zero depth) are kept.

    Attributes:
        points: (N, 3) float32, m.
        colors: (N, 3) uint8 RGB, or None.
        pixels: (N, 2) int32 (u, v) of each point in the image it came from, or None for
            unorganised clouds. Lets a line drawn on the image select points (step II).
        frame: Name of the frame the points are expressed in ("camera" or "robot").
    """

    points: NDArray[np.float32]
    colors: NDArray[np.uint8] | None = None
    pixels: NDArray[np.int32] | None = None
    frame: str = "camera"
    meta: dict[str, object] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=np.float32)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"points must have shape (N, 3), got {p.shape}")
        n = len(p)
        for name in ("colors", "pixels"):
            a = getattr(self, name)
            if a is not None and np.asarray(a).shape != (n, 3 if name == "colors" else 2):
                raise InputError(f"{name} must match points: shape {(n,)} rows, got {np.shape(a)}")
        object.__setattr__(self, "points", p)
        if self.colors is not None:
            object.__setattr__(self, "colors", np.asarray(self.colors, dtype=np.uint8))
        if self.pixels is not None:
            object.__setattr__(self, "pixels", np.asarray(self.pixels, dtype=np.int32))

    def __len__(self) -> int:
        return len(self.points)

    def select(self, mask_or_index: NDArray[np.bool_] | NDArray[np.integer]) -> PointCloud:
        """The subset of points given by a boolean mask (N,) or an index array."""
        return PointCloud(
            self.points[mask_or_index],
            None if self.colors is None else self.colors[mask_or_index],
            None if self.pixels is None else self.pixels[mask_or_index],
            self.frame,
            self.meta,
        )
