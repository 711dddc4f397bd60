"""Reading and setting the robot's state in a compiled model: home pose, hand closure, the
wrist F/T sensors and the head camera's pose."""

from __future__ import annotations

from collections.abc import Mapping

import mujoco
import numpy as np
from numpy.typing import NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.sim.robot._layout import LAYOUT, SIDES, ArmarLayout

# MuJoCo cameras look along -z with y up; OpenCV along +z with y down: 180° about x.
R_MUJOCO_OPENCV = np.diag([1.0, -1.0, -1.0])

# A hand commanded closed whose fingers and thumb both reach this closure holds nothing: closed
# on nothing they read 0.989-0.995, pinching a thin edge 0.970-0.974 (docs/results.md; the
# executor's ``ExecutorConfig.empty_closure`` is the same).
EMPTY_CLOSURE = 0.985


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        what = mujoco.mju_type2Str(kind).removeprefix("mjOBJ_").lower()
        raise InputError(
            f"model has no {what} named {name!r}; was the robot attached with a prefix? "
            "Use ArmarLayout(prefix=...)"
        )
    return int(i)


def set_joint_targets(
    model: mujoco.MjModel, data: mujoco.MjData, targets: Mapping[str, float]
) -> None:
    """Set the servo targets (``data.ctrl``) of the joints named in ``targets``, rad or m."""
    for name, value in targets.items():
        data.ctrl[_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)] = value


def set_home(model: mujoco.MjModel, data: mujoco.MjData, *, layout: ArmarLayout = LAYOUT) -> None:
    """Put the robot in its home pose at rest, servos holding it, hands open; runs mj_forward.

    Only the robot's joints are touched, so it works in any world that contains the robot.
    """
    for name, value in layout.home_pose().items():
        j = _id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        data.qpos[model.jnt_qposadr[j]] = value
        data.qvel[model.jnt_dofadr[j]] = 0.0
    set_joint_targets(model, data, layout.home_pose())
    for side in SIDES:
        for act in layout.hand_actuators(side):
            a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, act)
            if a >= 0:
                data.ctrl[a] = 0.0
    mujoco.mj_forward(model, data)


def hand_closure(
    model: mujoco.MjModel, data: mujoco.MjData, side: str, *, layout: ArmarLayout = LAYOUT
) -> tuple[float, ...]:
    """Closure of the hand on ``side``, (fingers, thumb) for the ARMAR-6 hand: 0 = open,
    1 = at the closed limit."""
    values = []
    for name in layout.closure_sensors(side):
        s = _id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        values.append(float(data.sensordata[model.sensor_adr[s]]))
    return tuple(values)


def hand_is_empty(
    model: mujoco.MjModel, data: mujoco.MjData, side: str, *, layout: ArmarLayout = LAYOUT
) -> bool:
    """Whether a hand commanded closed holds nothing: fingers and thumb reached their limits."""
    return min(hand_closure(model, data, side, layout=layout)) >= EMPTY_CLOSURE


def wrist_wrench(
    model: mujoco.MjModel, data: mujoco.MjData, side: str, *, layout: ArmarLayout = LAYOUT
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Force (3,), N, and torque (3,), N m, the arm exerts on the hand, robot (world) frame.

    At rest and empty the force is the hand's weight, pointing up. Pressing the hand onto a
    surface adds the contact force: the paper's contact detection (step VI) thresholds it.
    """
    force_site, torque_site = wrist_wrench_local(model, data, side, layout=layout)
    site = _id(model, mujoco.mjtObj.mjOBJ_SITE, layout.ft_site(side))
    R_world_site = data.site_xmat[site].reshape(3, 3)
    return R_world_site @ force_site, R_world_site @ torque_site


def wrist_wrench_local(
    model: mujoco.MjModel, data: mujoco.MjData, side: str, *, layout: ArmarLayout = LAYOUT
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Force (3,), N, and torque (3,), N m, the arm exerts on the hand, in the sensor's own
    frame (site ``layout.ft_site(side)``): the readings themselves."""
    force_name, torque_name = layout.ft_sensor_names(side)
    f = _id(model, mujoco.mjtObj.mjOBJ_SENSOR, force_name)
    t = _id(model, mujoco.mjtObj.mjOBJ_SENSOR, torque_name)
    # MuJoCo's force/torque sensors give the parent's (arm's) wrench on the child (hand).
    force_site = data.sensordata[model.sensor_adr[f] : model.sensor_adr[f] + 3].copy()
    torque_site = data.sensordata[model.sensor_adr[t] : model.sensor_adr[t] + 3].copy()
    return force_site, torque_site


def T_robot_head_camera(
    model: mujoco.MjModel, data: mujoco.MjData, *, layout: ArmarLayout = LAYOUT
) -> SE3:
    """Pose of the head camera's OpenCV frame (x right, y down, z forward) in the world frame:
    the simulator's camera, ground truth (``SimRobot`` reports its kinematic model's instead).

    In the cell the world frame is the odometry frame, the robot frame where the platform
    started. Needs ``mj_forward`` (or a step) since the last change of ``qpos``.
    """
    c = _id(model, mujoco.mjtObj.mjOBJ_CAMERA, layout.head_camera)
    R_world_mjcam = data.cam_xmat[c].reshape(3, 3)
    return SE3.from_rotation_and_translation(R_world_mjcam @ R_MUJOCO_OPENCV, data.cam_xpos[c])


def T_robot_tcp(
    model: mujoco.MjModel, data: mujoco.MjData, side: str, *, layout: ArmarLayout = LAYOUT
) -> SE3:
    """Pose of the TCP site of the hand on ``side`` in the world frame (the simulator's)."""
    s = _id(model, mujoco.mjtObj.mjOBJ_SITE, layout.tcp_site(side))
    return SE3.from_rotation_and_translation(
        data.site_xmat[s].reshape(3, 3), data.site_xpos[s].copy()
    )
