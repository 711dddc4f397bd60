"""ARMAR-6 as an MjSpec: the ``armar`` package's kinematics and meshes, with our collision
primitives, servos, head joints, head camera and articulated hands."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from affordgrasp.geometry import SE3, quaternion_from_matrix
from affordgrasp.io import CameraIntrinsics
from affordgrasp.robot import _joints as urdf_names
from affordgrasp.robot._joints import HEAD_PAN_RANGE, HEAD_TILT_RANGE
from affordgrasp.sim.robot._errors import RobotModelError
from affordgrasp.sim.robot._hands import (
    ROBOT_CONAFFINITY,
    ROBOT_CONTYPE,
    hand_model,
    hand_spec,
)
from affordgrasp.sim.robot._layout import (
    ARM_JOINT_KEYS,
    LAYOUT,
    SIDES,
)
from affordgrasp.sim.robot._physics import (
    DEFAULT_PHYSICS,
    PhysicsOptions,
    apply_physics_options,
)
from affordgrasp.sim.robot._platform import add_platform_joints, tune_platform_drive
from affordgrasp.sim.robot._urdf import cleaned_urdf

# Head RGB-D camera: 640 x 480 with the team's intrinsics (fy = 432.97 px, 58.0° vertical).
HEAD_CAMERA_INTRINSICS = CameraIntrinsics(
    width=640, height=480, fx=432.97146126514167, fy=432.97146126514167, cx=319.5, cy=239.5
)
HEAD_CAMERA_FOVY_DEG = float(np.rad2deg(2 * np.arctan(240 / HEAD_CAMERA_INTRINSICS.fy)))
# Mounted in the face between the eyes, pitched 60° down towards the table in front, as the
# team's layout has it; with the torso up and the head level (home) it sits here, robot frame.
HEAD_CAMERA_PITCH_DEG = 60.0
HEAD_CAMERA_POS_HOME = (0.205, 0.0, 1.73)

# Where the hand's flange frame sits in the last wrist link: the URDF's rigid hand starts at
# z = 0.1455 m on the link axis, palm facing the link's -x (so the hand frame turns 180° about z).
T_WRIST_FLANGE = SE3(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.1455]))


@dataclass(frozen=True)
class JointServo:
    """Dynamics and position servo of one robot joint.

    Attributes:
        kp: Stiffness, N m/rad (N/m for the torso).
        damping: Joint damping, N m s/rad; the servo adds critical damping on top.
        armature: Reflected rotor inertia, kg m².
        effort: Force limit of the servo, N m (N).
    """

    kp: float
    damping: float
    armature: float
    effort: float


# Stiff servos: with gravity compensation on the links they only carry the hand and its load;
# 1.5 kg at 0.8 m sags the shoulder by 12 N m / 3000 = 4 mrad.
ARM_SERVOS: tuple[JointServo, ...] = (
    JointServo(kp=3000.0, damping=2.0, armature=0.4, effort=240.0),  # cla1
    JointServo(kp=3000.0, damping=2.0, armature=0.4, effort=200.0),  # sho1
    JointServo(kp=2500.0, damping=2.0, armature=0.3, effort=200.0),  # sho2
    JointServo(kp=1500.0, damping=1.0, armature=0.2, effort=200.0),  # sho3
    JointServo(kp=1500.0, damping=1.0, armature=0.2, effort=200.0),  # elb1
    JointServo(kp=600.0, damping=0.5, armature=0.08, effort=100.0),  # elb2
    JointServo(kp=400.0, damping=0.5, armature=0.05, effort=60.0),  # wri1
    JointServo(kp=400.0, damping=0.5, armature=0.05, effort=60.0),  # wri2
)
TORSO_SERVO = JointServo(kp=40000.0, damping=200.0, armature=5.0, effort=2000.0)
HEAD_SERVO = JointServo(kp=100.0, damping=0.5, armature=0.02, effort=20.0)

_VISUAL_GROUP = 2
_COLLISION_GROUP = 3


@dataclass(frozen=True)
class _Prim:
    """A collision primitive in a link's frame: box (half sizes), sphere or capsule (fromto)."""

    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fromto: tuple[float, ...] | None = None


def _box(center: Sequence[float], half: Sequence[float]) -> _Prim:
    return _Prim("box", tuple(half), (center[0], center[1], center[2]))


def _capsule(a: Sequence[float], b: Sequence[float], r: float) -> _Prim:
    return _Prim("capsule", (r,), fromto=(*a, *b))


def _sphere(center: Sequence[float], r: float) -> _Prim:
    return _Prim("sphere", (r,), (center[0], center[1], center[2]))


# Fitted by hand to the bounds of the package's collision meshes, in each link's own frame.
# The wheeled platform's frame is the robot frame turned -90° about z (its +y is forward).
_COLLISION: dict[str, tuple[_Prim, ...]] = {
    "platform": (
        _box((0, 0, 0.15), (0.34, 0.49, 0.13)),
        _box((0, -0.145, 0.39), (0.30, 0.345, 0.11)),
        _box((-0.06, 0, 0.634), (0.24, 0.10, 0.134)),
    ),
    "torso": (_box((0, 0, 0.10), (0.165, 0.099, 0.108)), _box((0, 0, -0.30), (0.10, 0.06, 0.30))),
    "neck_lower": (_box((0, 0, -0.119), (0.073, 0.162, 0.04)),),
    "head": (_box((0, 0.20, 0.058), (0.12, 0.125, 0.145)),),
    "arm_base": (_box((0, -0.014, 0.005), (0.059, 0.073, 0.095)),),
    "arm_cla1": (_box((0, 0.095, 0.014), (0.062, 0.133, 0.103)),),
    "arm_sho1": (_sphere((0, 0, 0.008), 0.09),),
    "arm_sho2": (_capsule((-0.005, 0.05, 0.003), (-0.005, 0.14, 0.003), 0.08),),
    "arm_sho3": (_capsule((-0.003, -0.032, 0.29), (-0.003, -0.032, 0.41), 0.075),),
    "arm_elb1": (_capsule((-0.12, 0.003, 0), (-0.02, 0.003, 0), 0.065),),
    "arm_elb2": (_capsule((0, 0.014, 0.245), (0, 0.014, 0.357), 0.068),),
    "arm_wri1": (_sphere((0.007, 0, -0.0015), 0.058),),
    "arm_wri2": (_box((0, 0, 0.0555), (0.045, 0.067, 0.0905)),),
}

_PRIM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
}

# URDF name -> our name, for bodies (joints get the names of the bodies they move).
_BODY_NAMES: dict[str, str] = {
    "platform": "platform",
    "torso": "torso",
    "lower_neck": "neck_lower",
    "middle_neck": "neck_middle",
    "upper_neck": "head",
}
for _side, _r in urdf_names.URDF_ARM_SUFFIX.items():
    _BODY_NAMES[f"arm_cla_{_r}"] = f"{_side}_arm_base"
    for _key, _link in zip(ARM_JOINT_KEYS, urdf_names.URDF_ARM_LINKS, strict=True):
        _BODY_NAMES[f"arm_{_link}_{_r}"] = f"{_side}_arm_{_key}"

# Our joint name -> the URDF's (``Robot.joint_positions`` reports by the URDF's names; the
# head's joints, which the URDF welds, are named in its manner).
URDF_JOINT_NAMES: dict[str, str] = {
    LAYOUT.torso_joint: urdf_names.TORSO_JOINT,
    **dict(zip(LAYOUT.head_joints, urdf_names.HEAD_JOINTS, strict=True)),
}
for _side in SIDES:
    _ours, _theirs = LAYOUT.arm_joints(_side), urdf_names.urdf_arm_joints(_side)
    URDF_JOINT_NAMES.update(zip(_ours, _theirs, strict=True))

# Head body frame at zero head joints, robot frame, torso up: x = robot y, y = up, z = forward.
_R_ROBOT_HEAD0 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
_P_ROBOT_HEAD0 = np.array([0.0, 0.0, 1.5635])


def armar6_spec(
    *,
    hand: str = "armar6",
    physics: PhysicsOptions | None = DEFAULT_PHYSICS,
    mobile_base: bool = False,
) -> mujoco.MjSpec:
    """ARMAR-6 with a hand on each arm, standing at the origin of the robot frame.

    The robot frame: z up, origin on the floor under the platform's centre, +x forward. The
    platform is fixed there, or with ``mobile_base`` it moves on planar joints x, y and yaw
    (``ArmarLayout.base_joints``: the robot frame's pose in the odometry frame, the frame it
    started in) with velocity-commanded drives (``affordgrasp.sim.robot._platform``); the
    wheels are not simulated. The torso's height, the head's pan and tilt and both 8-DoF arms
    have position servos named as their joints (``ArmarLayout``).
    Links are gravity compensated (``gravcomp``), the hands are not, so the wrist F/T sensors
    read the hands' weight. Robot geoms collide with the world only, never with the robot.

    Attach it into a world with ``frame.attach_body(spec.worldbody.first_body(), prefix, "")``
    (then use ``ArmarLayout(prefix=prefix)``), or use it as the world itself. Keyframe
    ``home`` holds the home pose; ``set_home`` sets it on any model that contains the robot.

    Args:
        hand: Registered hand mounted on both wrists (mirrored on the left).
        physics: Global options of the returned spec. A world that attaches the robot keeps
            its own options and MuJoCo warns about every one that differs: pass ``None`` to
            leave MuJoCo's defaults here, or give the world ``apply_physics_options``.
        mobile_base: Put the platform on its actuated planar joints. Off by default: three
            more degrees of freedom change MuJoCo's solution of every contact a little (the
            solver's scaling, the contacts' softness, the drives' compliance), and a pile
            amplifies that, so the fixed robot's episodes would not repeat.
    """
    hand_model(hand)  # fail early on an unknown hand
    spec = mujoco.MjSpec.from_file(str(cleaned_urdf("armar6")))
    spec.modelname = "armar6"
    if physics is not None:
        apply_physics_options(spec, physics)
    _rename(spec)
    _replace_collision_geoms(spec)
    _add_head_joints_and_camera(spec)
    if mobile_base:
        add_platform_joints(spec)
    _set_servos(spec)
    for body in spec.bodies:
        if body.name != "world":
            body.gravcomp = 1.0
    for side in SIDES:
        _mount_hand(spec, hand, side)
    model, home_qpos = _add_home_key(spec)
    if mobile_base:
        tune_platform_drive(spec, model, home_qpos)
    return spec


def _rename(spec: mujoco.MjSpec) -> None:
    for old, new in _BODY_NAMES.items():
        body = spec.body(old)
        if body is None:
            raise RobotModelError(f"the ARMAR-6 URDF has no link {old!r}; is 'armar' too new?")
        body.name = new
        for joint in body.joints:
            joint.name = new


def _replace_collision_geoms(spec: mujoco.MjSpec) -> None:
    """Visual meshes to group 2 (no contacts); collision meshes replaced by primitives."""
    used: set[str] = set()
    for geom in list(spec.geoms):
        if geom.contype == 0 and geom.conaffinity == 0:
            geom.group = _VISUAL_GROUP
            used.add(geom.meshname)
        else:
            spec.delete(geom)
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)
    for body in spec.bodies:
        key = body.name.removeprefix("left_").removeprefix("right_")
        for i, prim in enumerate(_COLLISION.get(key, ())):
            geom = body.add_geom(
                name=f"{body.name}/collision{i}",
                type=_PRIM_TYPES[prim.kind],
                size=list(prim.size) + [0.0] * (3 - len(prim.size)),
                pos=list(prim.pos),
                contype=ROBOT_CONTYPE,
                conaffinity=ROBOT_CONAFFINITY,
                group=_COLLISION_GROUP,
                rgba=[0.8, 0.3, 0.3, 0.4],
            )
            if prim.fromto is not None:
                geom.fromto = list(prim.fromto)


def _add_head_joints_and_camera(spec: mujoco.MjSpec) -> None:
    head = spec.body("head")
    pan, tilt = LAYOUT.head_joints
    # In the head frame, robot z is +y and robot y is +x; tilting down turns about robot +y.
    for name, axis, rng in ((pan, (0, 1, 0), HEAD_PAN_RANGE), (tilt, (1, 0, 0), HEAD_TILT_RANGE)):
        head.add_joint(
            name=name,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=list(axis),
            range=list(rng),
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
    p = np.deg2rad(HEAD_CAMERA_PITCH_DEG)
    # MuJoCo camera axes in the robot frame: x = image right (robot -y), z = backwards.
    z_cam = -np.array([np.cos(p), 0.0, -np.sin(p)])
    x_cam = np.array([0.0, -1.0, 0.0])
    R_robot_cam = np.stack([x_cam, np.cross(z_cam, x_cam), z_cam], axis=1)
    R_head_cam = _R_ROBOT_HEAD0.T @ R_robot_cam
    p_head_cam = _R_ROBOT_HEAD0.T @ (np.asarray(HEAD_CAMERA_POS_HOME) - _P_ROBOT_HEAD0)
    cam = head.add_camera(
        name=LAYOUT.head_camera,
        pos=p_head_cam.tolist(),
        quat=quaternion_from_matrix(R_head_cam).tolist(),
        fovy=HEAD_CAMERA_FOVY_DEG,
    )
    cam.resolution = [HEAD_CAMERA_INTRINSICS.width, HEAD_CAMERA_INTRINSICS.height]


def _set_servos(spec: mujoco.MjSpec) -> None:
    servos: list[tuple[str, JointServo]] = [(LAYOUT.torso_joint, TORSO_SERVO)]
    servos += [(name, HEAD_SERVO) for name in LAYOUT.head_joints]
    for side in SIDES:
        servos += list(zip(LAYOUT.arm_joints(side), ARM_SERVOS, strict=True))
    for name, servo in servos:
        joint = spec.joint(name)
        if joint is None:
            raise RobotModelError(f"ARMAR-6 model has no joint {name!r}")
        joint.damping = [servo.damping, 0.0, 0.0]
        joint.armature = servo.armature
        joint.frictionloss = 0.0
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=servo.kp, dampratio=1.0)
        act.forcerange = [-servo.effort, servo.effort]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        if _is_limited(joint):
            act.ctrlrange = list(joint.range)
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE


def _is_limited(joint: mujoco.MjsJoint) -> bool:
    if joint.limited == mujoco.mjtLimited.mjLIMITED_AUTO:
        return bool(joint.range[0] < joint.range[1])
    return bool(joint.limited == mujoco.mjtLimited.mjLIMITED_TRUE)


def _mount_hand(spec: mujoco.MjSpec, hand: str, side: str) -> None:
    model = hand_model(hand)
    child = hand_spec(hand, side=side)
    wrist = spec.body(LAYOUT.arm_bodies(side)[-1])
    frame = wrist.add_frame(pos=T_WRIST_FLANGE.translation, quat=T_WRIST_FLANGE.wxyz)
    frame.attach_body(child.body(model.root_body), LAYOUT.hand_prefix(side), "")


def _add_home_key(spec: mujoco.MjSpec) -> tuple[mujoco.MjModel, NDArray[np.float64]]:
    """Keyframe ``home``: the home pose held by the servos, hands open, platform at the origin
    (it survives attach). Returns the model compiled before and the key's joint positions."""
    try:
        model = spec.compile()
    except ValueError as e:
        raise RobotModelError(f"the ARMAR-6 model does not compile: {e}") from None
    qpos = model.qpos0.copy()
    ctrl = np.zeros(model.nu)
    for name, value in LAYOUT.home_pose().items():
        qpos[model.joint(name).qposadr[0]] = value
        ctrl[model.actuator(name).id] = value
    spec.add_key(name="home", qpos=qpos.tolist(), ctrl=ctrl.tolist())
    return model, qpos
