"""Simulated ARMAR-6: the robot, its hands, the floating-hand rig and their element names.

``armar6_spec()`` builds the robot from the ``armar`` package's URDF and meshes (cleaned at
run time, never copied here) with two articulated hands, its platform fixed or, with
``mobile_base``, on driven planar joints (``BaseLimits``, the ``BaseRamp`` reference);
``KinematicModel`` is the robot's own model of where its camera and hands are, from its joint
positions; ``hand_spec(name)`` and ``floating_hand_spec(name)`` give a hand alone or on a
6-DoF actuated base. Hands register by
name (``register_hand``). ``ArmarLayout`` names every joint, actuator, site, sensor and the
head camera; the functions in ``_state`` read and set the robot in a compiled model.
"""

from affordgrasp.sim.robot._armar6 import (
    ARM_SERVOS,
    HEAD_CAMERA_FOVY_DEG,
    HEAD_CAMERA_INTRINSICS,
    HEAD_CAMERA_PITCH_DEG,
    HEAD_CAMERA_POS_HOME,
    T_WRIST_FLANGE,
    URDF_JOINT_NAMES,
    JointServo,
    armar6_spec,
)
from affordgrasp.sim.robot._errors import RobotModelError
from affordgrasp.sim.robot._hands import (
    FLOATING_BASE,
    FLOATING_JOINTS,
    ROBOT_CONAFFINITY,
    ROBOT_CONTYPE,
    HandModel,
    floating_hand_ctrl,
    floating_hand_spec,
    floating_hand_T_world_tcp,
    hand_model,
    hand_spec,
    register_hand,
    registered_hands,
)
from affordgrasp.sim.robot._kinematic_model import KinematicModel
from affordgrasp.sim.robot._layout import (
    ARM_JOINT_KEYS,
    BASE_JOINTS,
    HEAD_CAMERA,
    HEAD_JOINTS,
    HOME_TCP_POSITIONS,
    LAYOUT,
    LEFT_ARM_JOINTS,
    RIGHT_ARM_JOINTS,
    SIDES,
    TORSO_JOINT,
    ArmarLayout,
    Side,
    closure_sensors,
    ft_sensor_names,
    hand_actuators,
    tcp_site,
)
from affordgrasp.sim.robot._physics import DEFAULT_PHYSICS, PhysicsOptions, apply_physics_options
from affordgrasp.sim.robot._platform import (
    BASE_RANGE_XY,
    BASE_RANGE_YAW,
    DEFAULT_BASE_LIMITS,
    PLATFORM_DRIVE,
    BaseLimits,
    BaseRamp,
    PlatformDrive,
    clip_base_pose,
)
from affordgrasp.sim.robot._state import (
    EMPTY_CLOSURE,
    R_MUJOCO_OPENCV,
    T_robot_head_camera,
    T_robot_tcp,
    hand_closure,
    hand_is_empty,
    set_home,
    set_joint_targets,
    wrist_wrench,
    wrist_wrench_local,
)
from affordgrasp.sim.robot._urdf import cleaned_urdf

__all__ = [
    "ARM_JOINT_KEYS",
    "ARM_SERVOS",
    "BASE_JOINTS",
    "BASE_RANGE_XY",
    "BASE_RANGE_YAW",
    "DEFAULT_BASE_LIMITS",
    "DEFAULT_PHYSICS",
    "EMPTY_CLOSURE",
    "FLOATING_BASE",
    "FLOATING_JOINTS",
    "HEAD_CAMERA",
    "HEAD_CAMERA_FOVY_DEG",
    "HEAD_CAMERA_INTRINSICS",
    "HEAD_CAMERA_PITCH_DEG",
    "HEAD_CAMERA_POS_HOME",
    "HEAD_JOINTS",
    "HOME_TCP_POSITIONS",
    "LAYOUT",
    "LEFT_ARM_JOINTS",
    "PLATFORM_DRIVE",
    "RIGHT_ARM_JOINTS",
    "ROBOT_CONAFFINITY",
    "ROBOT_CONTYPE",
    "R_MUJOCO_OPENCV",
    "SIDES",
    "TORSO_JOINT",
    "T_WRIST_FLANGE",
    "URDF_JOINT_NAMES",
    "ArmarLayout",
    "BaseLimits",
    "BaseRamp",
    "HandModel",
    "JointServo",
    "KinematicModel",
    "PhysicsOptions",
    "PlatformDrive",
    "RobotModelError",
    "Side",
    "T_robot_head_camera",
    "T_robot_tcp",
    "apply_physics_options",
    "armar6_spec",
    "cleaned_urdf",
    "clip_base_pose",
    "closure_sensors",
    "floating_hand_T_world_tcp",
    "floating_hand_ctrl",
    "floating_hand_spec",
    "ft_sensor_names",
    "hand_actuators",
    "hand_closure",
    "hand_is_empty",
    "hand_model",
    "hand_spec",
    "register_hand",
    "registered_hands",
    "set_home",
    "set_joint_targets",
    "tcp_site",
    "wrist_wrench",
    "wrist_wrench_local",
]
