from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.io import CameraIntrinsics, PointCloud

Arm = Literal["right", "left"]
ARMS: tuple[Arm, ...] = ("right", "left")


@dataclass(frozen=True)
class CameraFrame:
    """One RGB-D observation as a real robot delivers it.

    Attributes:
        cloud_camera: Valid points in the camera frame (OpenCV axes), m, with pixels and colours.
        T_robot_camera: Camera pose in the robot frame (the odometry frame, see ``Robot``) from
            the robot's own kinematics (platform odometry, torso and head joints) at capture
            time.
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

    Everything here is what a real robot has: camera frames, its own joint states (the
    platform's among them: its odometry), the wrist force-torque sensors and its clock. A real
    ARMAR-6 driver implements the same methods. Motions are commanded as joint position
    targets and a platform target pose (the servo loops are the robot's); ``wait`` lets time
    pass while the robot tracks them (a simulator steps physics, a real robot sleeps).

    The robot frame every pose here is given in is the odometry frame: the platform's frame
    where the robot started (z up, x forward, origin on the floor under the platform's
    centre), the frame the known boxes are given in. While the platform has not moved it is
    the platform's frame too.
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

    def base_pose(self) -> SE3:
        """Pose of the platform (robot base frame) in the robot (odometry) frame, from the
        platform's own joint states: planar (translation in x, y; rotation about z)."""
        ...

    def set_base_target(self, x: float, y: float, yaw: float) -> None:
        """Drive the platform to ``x``, ``y`` (m) and ``yaw`` (rad, + turns left), odometry
        frame; it gets there under its speed and acceleration limits while time passes in
        ``wait``. Targets beyond the platform's range are clipped to it; a robot whose
        platform cannot move raises ``InputError``."""
        ...

    def base_moving(self) -> bool:
        """Whether the platform is still on its way to its target (False once it rests there;
        a platform blocked on the way stays True)."""
        ...

    def arm_joint_positions(self, arm: Arm) -> NDArray[np.float64]:
        """(8,) measured joint positions of ``arm``, rad, shoulder to wrist."""
        ...

    def joint_positions(self) -> dict[str, float]:
        """Measured positions of every body joint (``BODY_JOINTS``) by its URDF name: the
        torso's height (m), the head's pan and tilt and both arms' joints (rad). The
        platform's planar pose is ``base_pose``; the hands' closure ``hand_closure``."""
        ...

    def set_arm_targets(self, arm: Arm, q: NDArray[np.float64]) -> None:
        """(8,) joint position targets of ``arm``, rad."""
        ...

    def tcp_pose(self, arm: Arm) -> SE3:
        """Pose of ``arm``'s grasp centre (TCP) from forward kinematics of the measured joints
        (platform odometry included), robot frame."""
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


def drive_to(
    robot: Robot, x: float, y: float, yaw: float, *, timeout_s: float = 30.0, poll_s: float = 0.1
) -> bool:
    """Command the platform to ``x``, ``y`` (m), ``yaw`` (rad), odometry frame, and wait until
    it rests there or ``timeout_s`` of robot time have passed (checked every ``poll_s``).

    Returns whether it arrived; where it stands is ``robot.base_pose()`` either way.
    """
    if not (np.isfinite(timeout_s) and timeout_s >= 0 and np.isfinite(poll_s) and poll_s > 0):
        raise InputError(f"timeout_s must be >= 0 and poll_s > 0, got {timeout_s}, {poll_s}")
    robot.set_base_target(x, y, yaw)
    t_end = robot.time() + timeout_s
    while robot.base_moving():
        if robot.time() >= t_end:
            return False
        robot.wait(poll_s)
    return True
