"""The robot as the grasping loop sees it: one small protocol a simulated or a real ARMAR-6
implements (camera frames, joint states and targets, the platform's odometry and target pose,
TCP pose, wrist F/T, hands, clock), ``drive_to`` on top of it, and the body joints' names
(those of ARMAR-6's URDF, ``_joints``).

The simulated robot is ``affordgrasp.sim.sim_robot.SimRobot``; nothing here imports MuJoCo.
"""

from affordgrasp.robot._interface import ARMS, Arm, CameraFrame, Robot, drive_to
from affordgrasp.robot._joints import BODY_JOINTS, HEAD_JOINTS, TORSO_JOINT, urdf_arm_joints

__all__ = [
    "ARMS",
    "BODY_JOINTS",
    "HEAD_JOINTS",
    "TORSO_JOINT",
    "Arm",
    "CameraFrame",
    "Robot",
    "drive_to",
    "urdf_arm_joints",
]
