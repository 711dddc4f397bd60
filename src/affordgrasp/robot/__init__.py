"""The robot as the grasping loop sees it: one small protocol a simulated or a real ARMAR-6
implements (camera frames, joint states and targets, TCP pose, wrist F/T, hands, clock).

The simulated robot is ``affordgrasp.sim.sim_robot.SimRobot``; nothing here imports MuJoCo.
"""

from affordgrasp.robot._interface import ARMS, Arm, CameraFrame, Robot

__all__ = ["ARMS", "Arm", "CameraFrame", "Robot"]
