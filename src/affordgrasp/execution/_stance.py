"""Where the platform stands: stances for reaching grasps the start stance cannot.

The robot frame of the loop is the odometry frame: where the platform stood at the start, the
frame the known boxes are given in. The arm's self-model (``ArmKinematics``) is built around
the platform, so at another stance it is built again with the known boxes as the platform sees
them from there (:func:`boxes_seen_from`), and the robot is wrapped to report its poses in that
platform's frame (:class:`BaseFrameRobot`). The executor then runs unchanged at any stance.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError
from affordgrasp.execution._kinematics import ArmKinematics
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.robot import Arm, CameraFrame, Robot

__all__ = [
    "CLEAR_OF_TABLE_X",
    "DEFAULT_STANCES",
    "BaseFrameRobot",
    "Stance",
    "StanceModels",
    "boxes_seen_from",
    "route",
]


@dataclass(frozen=True)
class Stance:
    """A planar pose of the platform in the odometry frame: ``x``, ``y`` m, ``yaw`` rad."""

    x: float
    y: float
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if not all(np.isfinite(v) for v in (self.x, self.y, self.yaw)):
            raise InputError(f"a stance needs finite x, y, yaw, got {self}")

    def T_odom_base(self) -> SE3:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return SE3.from_rotation_and_translation(R, [self.x, self.y, 0.0])

    def to_list(self) -> list[float]:
        return [round(self.x, 4), round(self.y, 4), round(self.yaw, 4)]


# The start stance first, then back from the table and to its left: translations only. At the
# start the platform's foot reaches under the table, between its legs, so it cannot turn or
# move sideways there (its corners sweep into the legs); the target box's table is on its
# right.
DEFAULT_STANCES: tuple[Stance, ...] = (
    Stance(0.0, 0.0),
    Stance(-0.1, 0.0),
    Stance(-0.25, 0.2),
    Stance(-0.25, -0.1),
)

# Sideways moves happen this far back from the start (odometry x, m), where the platform's foot
# is clear of the source table's legs: a route goes back, across, then forward.
CLEAR_OF_TABLE_X = -0.25


def route(start: Stance, goal: Stance) -> list[Stance]:
    """Waypoints from ``start`` to ``goal`` (``goal`` last): straight when only x changes,
    else back to ``CLEAR_OF_TABLE_X``, across, and forward."""
    if abs(start.y - goal.y) < 1e-6 and abs(start.yaw - goal.yaw) < 1e-6:
        return [goal]
    back = min(CLEAR_OF_TABLE_X, start.x, goal.x)
    out = [Stance(back, start.y, start.yaw), Stance(back, goal.y, goal.yaw), goal]
    return [w for k, w in enumerate(out) if k == 0 or w != out[k - 1]]


def boxes_seen_from(boxes: Mapping[str, BoxSpec], T_odom_base: SE3) -> dict[str, BoxSpec]:
    """The known boxes (odometry frame) in the frame of a platform at ``T_odom_base``."""
    T_base_odom = T_odom_base.inverse()
    R = T_base_odom.rotation()
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    out = {}
    for name, b in boxes.items():
        c = T_base_odom.apply(np.asarray(b.center, dtype=np.float64))
        out[name] = BoxSpec(
            center=(float(c[0]), float(c[1]), float(c[2])), size=b.size, yaw=b.yaw + yaw
        )
    return out


@dataclass
class StanceModels:
    """One self-model per stance, built on first use (about a second each)."""

    boxes: Mapping[str, BoxSpec]
    home: ArmKinematics
    _built: dict[Stance, ArmKinematics] = field(default_factory=dict)

    def __call__(self, stance: Stance) -> ArmKinematics:
        if stance == Stance(0.0, 0.0):
            return self.home
        if stance not in self._built:
            self._built[stance] = ArmKinematics(boxes_seen_from(self.boxes, stance.T_odom_base()))
        return self._built[stance]


class BaseFrameRobot:
    """``robot`` as seen from its platform standing at ``T_odom_base``: a ``Robot`` whose
    poses, camera frames and wrenches are in that platform's frame, everything else passed
    through. The platform must not move while this is in use (the executor never drives it)."""

    def __init__(self, robot: Robot, T_odom_base: SE3) -> None:
        self._robot = robot
        self.arms: tuple[Arm, ...] = tuple(robot.arms)
        self.T_odom_base = T_odom_base
        self._T_base_odom = T_odom_base.inverse()

    def __repr__(self) -> str:
        return f"BaseFrameRobot({self._robot!r}, T_odom_base={self.T_odom_base!r})"

    # Passed through: time, joints, the hand and the platform (which must stay put).
    def time(self) -> float:
        return self._robot.time()

    def wait(self, duration: float) -> None:
        self._robot.wait(duration)

    def base_pose(self) -> SE3:
        return self._T_base_odom @ self._robot.base_pose()

    def set_base_target(self, x: float, y: float, yaw: float) -> None:
        raise InputError("BaseFrameRobot stands still: drive the platform with the robot itself")

    def base_moving(self) -> bool:
        return self._robot.base_moving()

    def arm_joint_positions(self, arm: Arm) -> NDArray[np.float64]:
        return self._robot.arm_joint_positions(arm)

    def joint_positions(self) -> dict[str, float]:
        return self._robot.joint_positions()

    def set_arm_targets(self, arm: Arm, q: NDArray[np.float64]) -> None:
        self._robot.set_arm_targets(arm, q)

    def set_hand(self, arm: Arm, closure: float) -> None:
        self._robot.set_hand(arm, closure)

    def hand_closure(self, arm: Arm) -> float:
        return self._robot.hand_closure(arm)

    def to_base(self, points_odom: ArrayLike) -> NDArray[np.float64]:
        """(N, 3) points from the odometry frame into the platform's, m."""
        out: NDArray[np.float64] = self._T_base_odom.apply(np.asarray(points_odom, float))
        return out

    def capture(self) -> CameraFrame:
        frame = self._robot.capture()
        return CameraFrame(
            cloud_camera=frame.cloud_camera,
            T_robot_camera=self._T_base_odom @ frame.T_robot_camera,
            intrinsics=frame.intrinsics,
            rgb=frame.rgb,
            stamp=frame.stamp,
        )

    def tcp_pose(self, arm: Arm) -> SE3:
        return self._T_base_odom @ self._robot.tcp_pose(arm)

    def wrist_wrench(self, arm: Arm) -> NDArray[np.float64]:
        w = np.asarray(self._robot.wrist_wrench(arm), dtype=np.float64)
        R = self._T_base_odom.rotation()
        return np.concatenate([R @ w[:3], R @ w[3:]])
