from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from affordgrasp.geometry import SE3
from affordgrasp.io import CameraIntrinsics, PointCloud

Arm = Literal["right", "left"]
ARMS: tuple[Arm, ...] = ("right", "left")


@dataclass(frozen=True)
class CameraFrame:
    """One RGB-D observation as a real robot delivers it.

    Attributes:
        cloud_camera: Valid points in the camera frame (OpenCV axes), m, with pixels and colours.
        T_robot_camera: Camera pose from the robot's own kinematics at capture time.
        intrinsics: Pinhole model of the camera.
        rgb: The colour image, or None.
        stamp: Robot time of the capture, s.
    """

    cloud_camera: PointCloud
    T_robot_camera: SE3
    intrinsics: CameraIntrinsics
    rgb: Image.Image | None
    stamp: float


@runtime_checkable
class Robot(Protocol):
    """What the grasping loop needs from a robot, simulated or real.

    Everything here is what a real robot has: camera frames, its own joint states, the wrist
    force-torque sensors and its clock. A real ARMAR-6 driver implements the same methods.
    Motions are commanded as joint position targets (the servo loop is the robot's); ``wait``
    lets time pass while the robot tracks them (a simulator steps physics, a real robot sleeps).
    """

    arms: tuple[Arm, ...]

    def capture(self) -> CameraFrame:
        """Grab one head-camera frame."""
        ...

    def time(self) -> float:
        """Robot time, s."""
        ...

    def wait(self, duration: float) -> None:
        """Let ``duration`` s pass while the servos track their targets."""
        ...

    def arm_joint_positions(self, arm: Arm) -> NDArray[np.float64]:
        """(8,) measured joint positions of ``arm``, rad, shoulder to wrist."""
        ...

    def set_arm_targets(self, arm: Arm, q: NDArray[np.float64]) -> None:
        """(8,) joint position targets of ``arm``, rad."""
        ...

    def tcp_pose(self, arm: Arm) -> SE3:
        """Pose of ``arm``'s grasp centre (TCP) from forward kinematics, robot frame."""
        ...

    def wrist_wrench(self, arm: Arm) -> NDArray[np.float64]:
        """(6,) force (N) then torque (N m) of ``arm``'s wrist F/T sensor: what the arm exerts
        on the hand, rotated into the robot frame with the arm's own kinematics.

        In the robot frame the hand's weight is a constant offset whatever the wrist's
        orientation, so a change in the reading means contact or load.
        """
        ...

    def set_hand(self, arm: Arm, closure: float) -> None:
        """Command ``arm``'s hand: 0 = open, 1 = fully closed."""
        ...

    def hand_closure(self, arm: Arm) -> float:
        """Measured closure of ``arm``'s hand in [0, 1] (1 = closed on nothing).

        For a hand with several actuators, the least closed one: a hand commanded closed
        holds something while any finger group is blocked short of its limit.
        """
        ...
