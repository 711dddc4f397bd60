"""Hands: a registry of MJCF hand models, mirrored left hands, and the floating-hand test rig.

A hand is an MJCF file that follows one contract, so that any registered hand can be mounted
on ARMAR-6's wrists or on the floating base:

- a root body ``hand`` whose frame is the wrist flange: +z from the wrist towards the
  fingertips, +x the palm normal (the side the fingers close towards), origin on the flange;
- a site ``tcp`` at the grasp centre (z approach, out of the palm; x closing direction);
- a site ``ft`` in the root body with ``force`` and ``torque`` sensors ``ft_force`` and
  ``ft_torque`` (the wrist force-torque sensor);
- actuators with ctrl 0 = open and 1 = closed, and closure sensors reading 0 = open and
  1 = at the closed limit (names listed in its ``HandModel``);
- collision geoms with contype 2 and conaffinity 1 (they touch the world, never the robot),
  visual geoms in group 2 with contype 0 and conaffinity 0, and no mesh if it must be mirrored.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.sim.robot._errors import RobotModelError
from affordgrasp.sim.robot._physics import apply_physics_options

ASSETS = Path(__file__).resolve().parent.parent / "assets"

# Collision bitmask shared by the robot and its hands: robot geoms (contype 2, conaffinity 1)
# collide with the world's default geoms (contype 1, conaffinity 1) but never with each other.
ROBOT_CONTYPE = 2
ROBOT_CONAFFINITY = 1


@dataclass(frozen=True)
class HandModel:
    """A registered hand: its MJCF file and the names (before prefixing) it defines.

    Attributes:
        name: Registry key (``hand_spec(name)``).
        path: MJCF file following the hand contract (see this module's docstring).
        actuators: Actuator names, ctrl 0 = open, 1 = closed.
        closure_sensors: Sensor names reading 0 = open, 1 = at the closed limit.
        description: One line for listings.
    """

    name: str
    path: Path
    actuators: tuple[str, ...]
    closure_sensors: tuple[str, ...]
    description: str = ""
    root_body: str = field(default="hand", init=False)
    tcp_site: str = field(default="tcp", init=False)
    ft_site: str = field(default="ft", init=False)
    ft_sensors: tuple[str, str] = field(default=("ft_force", "ft_torque"), init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))
        object.__setattr__(self, "actuators", tuple(self.actuators))
        object.__setattr__(self, "closure_sensors", tuple(self.closure_sensors))
        if not self.name or not self.actuators:
            raise InputError(f"a hand needs a name and at least one actuator, got {self!r}")


_HANDS: dict[str, HandModel] = {}


def register_hand(model: HandModel, *, replace: bool = False) -> HandModel:
    """Add a hand to the registry so ``hand_spec(model.name)`` and ``armar6_spec`` find it.

    The file is loaded and checked against the hand contract here, so a broken hand fails
    when it is registered rather than deep inside a cell build.
    """
    if model.name in _HANDS and not replace:
        raise InputError(
            f"a hand named {model.name!r} is registered already; pass replace=True to swap it"
        )
    _check_contract(model, _load(model))
    _HANDS[model.name] = model
    return model


def registered_hands() -> tuple[str, ...]:
    """Names of the registered hands, sorted."""
    return tuple(sorted(_HANDS))


def hand_model(name: str) -> HandModel:
    """The registered hand ``name``."""
    try:
        return _HANDS[name]
    except KeyError:
        known = ", ".join(registered_hands())
        raise InputError(f"no hand named {name!r}; registered hands: {known}") from None


def hand_spec(name: str = "armar6", *, side: str = "right") -> mujoco.MjSpec:
    """A fresh MjSpec of hand ``name``; ``side="left"`` mirrors it through its x-z plane.

    Names are unprefixed (``hand``, ``tcp``, ``fingers``...); attach it with a prefix such as
    ``"right_"`` to mount it.
    """
    if side not in ("left", "right"):
        raise InputError(f"side must be 'left' or 'right', got {side!r}")
    model = hand_model(name)
    spec = _load(model)
    if side == "left":
        _mirror_y(spec, model)
    return spec


def _load(model: HandModel) -> mujoco.MjSpec:
    if not model.path.is_file():
        raise RobotModelError(f"{model.path}: hand MJCF file not found (hand {model.name!r})")
    try:
        return mujoco.MjSpec.from_file(str(model.path))
    except ValueError as e:
        raise RobotModelError(f"{model.path}: MuJoCo cannot parse the hand: {e}") from None


def _check_contract(model: HandModel, spec: mujoco.MjSpec) -> None:
    missing = []
    if spec.body(model.root_body) is None:
        missing.append(f"body {model.root_body!r}")
    for site in (model.tcp_site, model.ft_site):
        if spec.site(site) is None:
            missing.append(f"site {site!r}")
    for sensor in (*model.ft_sensors, *model.closure_sensors):
        if spec.sensor(sensor) is None:
            missing.append(f"sensor {sensor!r}")
    for act in model.actuators:
        if spec.actuator(act) is None:
            missing.append(f"actuator {act!r}")
    if missing:
        raise RobotModelError(
            f"{model.path}: hand {model.name!r} lacks {', '.join(missing)} "
            "(see affordgrasp.sim.robot._hands for the hand contract)"
        )


# Reflection through the x-z plane: points p -> S p, rotations R -> S R S, which for a
# quaternion (w, x, y, z) is (w, -x, y, -z). Hinge axes are pseudo-vectors (a -> -S a) and
# slide axes plain vectors (a -> S a).
_S = np.array([1.0, -1.0, 1.0])


def _mirror_quat(q: ArrayLike) -> list[float]:
    w, x, y, z = np.asarray(q, float)
    return [w, -x, y, -z]


def _resolved_quat(spec: mujoco.MjSpec, element: object) -> list[float]:
    alt = element.alt  # type: ignore[attr-defined]
    if alt.type == mujoco.mjtOrientation.mjORIENTATION_QUAT:
        return list(element.quat)  # type: ignore[attr-defined]
    degree = spec.compiler.degree
    q = spec.resolve_orientation(degree, spec.compiler.eulerseq, alt)
    alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    return list(q)


def _mirror_y(spec: mujoco.MjSpec, model: HandModel) -> None:
    """Mirror every body, geom, site, joint and camera of ``spec`` through the x-z plane."""
    for geom in spec.geoms:
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            raise RobotModelError(
                f"{model.path}: geom {geom.name!r} is a mesh; mirroring a hand for the left arm "
                "supports primitive geoms only (or register a separate left-hand file)"
            )
    for body in spec.bodies:
        if body.name == "world":
            continue
        body.quat = _mirror_quat(_resolved_quat(spec, body))
        body.pos = list(_S * np.asarray(body.pos))
        body.ipos = list(_S * np.asarray(body.ipos))
        body.iquat = _mirror_quat(body.iquat)
    for geom in spec.geoms:
        geom.quat = _mirror_quat(_resolved_quat(spec, geom))
        geom.pos = list(_S * np.asarray(geom.pos))
        ft = np.asarray(geom.fromto, float)
        if np.all(np.isfinite(ft)):
            geom.fromto = list(np.tile(_S, 2) * ft)
    for site in spec.sites:
        site.quat = _mirror_quat(_resolved_quat(spec, site))
        site.pos = list(_S * np.asarray(site.pos))
    for cam in spec.cameras:
        cam.quat = _mirror_quat(_resolved_quat(spec, cam))
        cam.pos = list(_S * np.asarray(cam.pos))
    for joint in spec.joints:
        joint.pos = list(_S * np.asarray(joint.pos))
        axis = _S * np.asarray(joint.axis)
        joint.axis = list(-axis if joint.type == mujoco.mjtJoint.mjJNT_HINGE else axis)
    spec.modelname = f"{spec.modelname}_left"


_ARMAR6_HAND = HandModel(
    name="armar6",
    path=ASSETS / "armar6_hand.xml",
    actuators=("fingers", "thumb"),
    closure_sensors=("fingers_closure", "thumb_closure"),
    description="ARMAR-6-like underactuated five-finger hand: one actuator for the four "
    "fingers, one for the opposed thumb",
)
register_hand(_ARMAR6_HAND)


# --- Floating hand ---------------------------------------------------------------------------

FLOATING_JOINTS: tuple[str, ...] = (
    "floating_x",
    "floating_y",
    "floating_z",
    "floating_roll",
    "floating_pitch",
    "floating_yaw",
)
FLOATING_BASE = "floating_base"

# At zero joint positions the TCP is at the world origin, approaching straight down (its z along
# world -z), its x (thumb to fingers) along world +x: the top-down grasp of the paper.
_R_BASE_TCP = np.diag([1.0, -1.0, -1.0])


def floating_hand_spec(
    name: str = "armar6",
    *,
    side: str = "right",
    floor: bool = True,
    kp_translation: float = 4000.0,
    kp_rotation: float = 200.0,
) -> mujoco.MjSpec:
    """Hand ``name`` on a 6-DoF actuated base: for testing grasps without the arm.

    The base has three slide joints (world x, y, z) then three hinges (roll, pitch, yaw about
    the base's moving x, y, z axes), each with a position actuator named as its joint
    (``FLOATING_JOINTS``). ``floating_hand_ctrl(T_world_tcp)`` turns a TCP pose into the six
    targets. The base is weightless (gravcomp); the hand is not, so the wrist F/T sensor reads
    its weight and the slide servos carry it, as the arm would. The hand's elements carry the
    ``"{side}_"`` prefix, like on the robot, so ``ArmarLayout`` names apply.

    Args:
        name: Registered hand.
        side: ``"right"`` or ``"left"`` (mirrored).
        floor: Add a ground plane at z = 0 and a light.
        kp_translation: Slide servo stiffness, N/m.
        kp_rotation: Hinge servo stiffness, N m/rad.
    """
    if not (np.isfinite(kp_translation) and kp_translation > 0):
        raise InputError(f"kp_translation must be positive, N/m, got {kp_translation}")
    if not (np.isfinite(kp_rotation) and kp_rotation > 0):
        raise InputError(f"kp_rotation must be positive, N m/rad, got {kp_rotation}")
    model = hand_model(name)
    hand = hand_spec(name, side=side)
    spec = mujoco.MjSpec()
    spec.modelname = f"floating_{name}_{side}"
    apply_physics_options(spec)
    if floor:
        spec.worldbody.add_light(name="floating_light", pos=[0, 0, 2.0], dir=[0, 0, -1])
        spec.worldbody.add_geom(
            name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.05], rgba=[0.5] * 3 + [1]
        )
    base = spec.worldbody.add_body(
        name=FLOATING_BASE, gravcomp=1.0, mass=0.05, inertia=[1e-4, 1e-4, 1e-4]
    )
    axes = np.eye(3)
    for i, jname in enumerate(FLOATING_JOINTS):
        slide = i < 3
        base.add_joint(
            name=jname,
            type=mujoco.mjtJoint.mjJNT_SLIDE if slide else mujoco.mjtJoint.mjJNT_HINGE,
            axis=axes[i % 3],
            armature=0.5 if slide else 0.01,
        )
    # Added before the hand so that ctrl[0:6] are the base's targets; critically damped.
    for i, jname in enumerate(FLOATING_JOINTS):
        act = spec.add_actuator(name=jname, target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        kp, limit = (kp_translation, 300.0) if i < 3 else (kp_rotation, 40.0)
        act.set_to_position(kp=kp, dampratio=1.0)
        act.forcerange = [-limit, limit]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    # The hand hangs so that the TCP sits at the base origin with _R_BASE_TCP.
    hand_tcp = hand.site(model.tcp_site)
    T_hand_tcp = SE3(np.concatenate([_resolved_quat(hand, hand_tcp), hand_tcp.pos]))
    T_base_tcp = SE3.from_rotation_and_translation(_R_BASE_TCP, np.zeros(3))
    T_base_hand = T_base_tcp @ T_hand_tcp.inverse()
    frame = base.add_frame(pos=T_base_hand.translation, quat=T_base_hand.wxyz)
    frame.attach_body(hand.body(model.root_body), f"{side}_", "")
    return spec


def floating_hand_ctrl(T_world_tcp: SE3) -> NDArray[np.float64]:
    """Targets (6,) of the floating base that put the TCP at ``T_world_tcp``: m, m, m, rad x3."""
    R_world_base = T_world_tcp.rotation() @ _R_BASE_TCP.T
    angles = Rotation.from_matrix(R_world_base).as_euler("XYZ")
    return np.concatenate([T_world_tcp.translation, angles])


def floating_hand_T_world_tcp(qpos6: ArrayLike) -> SE3:
    """TCP pose the floating base's six joint positions (m, rad) put the hand in."""
    q = np.asarray(qpos6, float).reshape(6)
    R_world_base = Rotation.from_euler("XYZ", q[3:]).as_matrix()
    return SE3.from_rotation_and_translation(R_world_base @ _R_BASE_TCP, q[:3])
