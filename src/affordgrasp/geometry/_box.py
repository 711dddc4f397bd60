from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError


@dataclass(frozen=True)
class BoxSpec:
    """A box's inner volume, the only prior knowledge the paper allows.

    Attributes:
        center: Centre of the inner volume, shape (3,), m, robot frame (z up).
        size: Inner extent along the box's own x, y, z, shape (3,), m.
        yaw: Rotation about the robot's z axis, rad.
    """

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0

    def __post_init__(self) -> None:
        c = tuple(float(v) for v in np.asarray(self.center, float).reshape(-1))
        s = tuple(float(v) for v in np.asarray(self.size, float).reshape(-1))
        if len(c) != 3 or len(s) != 3:
            raise InputError(f"box center and size need 3 values each, got {c} and {s}")
        if not all(np.isfinite(c + s)) or not np.isfinite(self.yaw):
            raise InputError(f"box center, size and yaw must be finite, got {c}, {s}, {self.yaw}")
        if min(s) <= 0:
            raise InputError(f"box size must be positive along x, y and z, got {s}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "size", s)
        object.__setattr__(self, "yaw", float(self.yaw))

    @property
    def floor_z(self) -> float:
        """Height of the inner floor, m, robot frame."""
        return self.center[2] - self.size[2] / 2

    @property
    def top_z(self) -> float:
        """Height of the rim, m, robot frame."""
        return self.center[2] + self.size[2] / 2

    def R_robot_box(self) -> NDArray[np.float64]:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def to_box_frame(self, points_robot: ArrayLike) -> NDArray[np.float64]:
        """Points (N, 3), robot frame -> box frame (origin at the inner centre, box axes)."""
        p = np.asarray(points_robot, dtype=np.float64) - np.asarray(self.center)
        out: NDArray[np.float64] = p @ self.R_robot_box()
        return out

    def contains(self, points_robot: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """(N,) mask of points inside the inner volume shrunk by ``margin`` m on every side."""
        p = self.to_box_frame(points_robot)
        half = np.asarray(self.size) / 2 - margin
        mask: NDArray[np.bool_] = np.all(np.abs(p) <= half, axis=-1)
        return mask

    def wall_distance(self, points_robot: ArrayLike) -> NDArray[np.float64]:
        """(N,) horizontal distance, m, from each point to the nearest inner side wall."""
        p = self.to_box_frame(points_robot)
        half = np.asarray(self.size[:2]) / 2
        out: NDArray[np.float64] = np.min(half - np.abs(p[..., :2]), axis=-1)
        return out

    def wall_parts(
        self, thickness: float
    ) -> list[tuple[str, tuple[float, float, float], tuple[float, float, float]]]:
        """The open box around this inner volume as boxes: (name, centre, half size), m, in the
        box frame (origin at the inner centre); floor and walls start at the inner boundary.

        ``wall_front`` is at +x, ``wall_back`` at -x, ``wall_left`` at +y, ``wall_right`` at -y.
        """
        if not thickness > 0:
            raise InputError(f"wall thickness must be > 0 m, got {thickness}")
        sx, sy, sz = self.size
        t = thickness
        return [
            ("floor", (0.0, 0.0, -sz / 2 - t / 2), (sx / 2 + t, sy / 2 + t, t / 2)),
            ("wall_front", (sx / 2 + t / 2, 0.0, 0.0), (t / 2, sy / 2 + t, sz / 2)),
            ("wall_back", (-sx / 2 - t / 2, 0.0, 0.0), (t / 2, sy / 2 + t, sz / 2)),
            ("wall_left", (0.0, sy / 2 + t / 2, 0.0), (sx / 2, t / 2, sz / 2)),
            ("wall_right", (0.0, -sy / 2 - t / 2, 0.0), (sx / 2, t / 2, sz / 2)),
        ]

    def to_dict(self) -> dict[str, object]:
        return {"center": list(self.center), "size": list(self.size), "yaw": self.yaw}

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> BoxSpec:
        try:
            return cls(center=d["center"], size=d["size"], yaw=float(d.get("yaw", 0.0)))  # type: ignore[arg-type]
        except KeyError as e:
            raise InputError(f"box needs 'center' and 'size', missing {e}") from None
        except (TypeError, ValueError) as e:
            raise InputError(f"box is malformed: {e}") from None
