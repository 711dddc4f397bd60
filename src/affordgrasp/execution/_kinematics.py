"""What the robot knows about its own body: ARMAR-6's kinematics, inverse kinematics with mink,
and collision checks against itself and the known boxes and tables.

The model is compiled from ``armar6_spec()`` (the same description the simulator uses) with
only the 16 arm joints left: torso, head and fingers are fixed at the home pose (hands open).
The boxes and their tables are static collision geometry: their poses are the prior knowledge
the paper allows (``BoxSpec``). Objects are unknown, so they are not in this model.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import mink
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.robot import Arm

try:  # the robot model needs the sim extra (mujoco, armar); fail with advice, not a traceback
    from affordgrasp.sim import robot as _armar
except ImportError as e:  # pragma: no cover - only without the sim extra
    raise ImportError(
        f"affordgrasp.execution's kinematics need the ARMAR-6 model ({e}); "
        "install the sim extra: pip install -e '.[sim]'"
    ) from None

ARMS: tuple[Arm, ...] = ("right", "left")
N_ARM_JOINTS = 8

# A top-down grasp turned 180° about its approach (z) axis: the closing direction is sign-free.
R_FLIP_Z = np.diag([-1.0, -1.0, 1.0])

# Moving links of an arm that can hit the torso, the head or the other arm. The clavicle and
# shoulder links sit next to the torso by design, so they are only checked against the other
# arm's forearm and hand.
_DISTAL_LINKS = ("elb1", "elb2", "wri1", "wri2")
_PROXIMAL_LINKS = ("sho2", "sho3")
_BODY_PARTS = ("platform", "torso", "neck_lower", "head")
# Random configurations whose TCP poses seed IK restarts; the nearest in position plus this
# many metres per radian of rotation are tried first.
_LIBRARY_SIZE = 4000
# Largest extra clearance a collision query may ask for, m.
MAX_EXTRA_CLEARANCE = 0.03
_SEED_M_PER_RAD = 0.15
_OBSTACLE_PREFIX = "known/"
_GHOST_PREFIX = "ghost/"
# Robot geoms (contype 2, conaffinity 1) touch the obstacles (1, 1) but not each other; the ghost
# hands touch nothing by contact bits, only through explicit pairs with the obstacles.
_OBSTACLE_CONTYPE, _OBSTACLE_CONAFFINITY = 1, 1
_GHOST_CONTYPE, _GHOST_CONAFFINITY = 0, 0


@dataclass(frozen=True, kw_only=True)
class KinematicsConfig:
    """Inverse kinematics and collision-check settings.

    Attributes:
        position_tolerance: IK succeeds within this TCP position error, m.
        rotation_tolerance: ... and this TCP rotation error, rad.
        max_iterations: Most mink steps per seed.
        stall_iterations: A seed is given up when its error has not dropped by 1 % in this
            many steps.
        restarts: Seeds tried after ``q_seed`` when it does not converge: home, then random
            configurations (seeded) whose TCP pose is nearest the target.
        orientation_cost: Weight of the rotation error against the position error, m/rad.
        lm_damping: Levenberg-Marquardt damping of the frame task (robust far from the target).
        solver: QP solver mink uses (installed with qpsolvers).
        wall: Thickness of the known boxes' walls and floors, m.
        table_overhang: The table top beyond a box's outer walls, m.
        table_thickness: m.
        clearance: Distance below which two geoms count as colliding, m (0: only overlap).
        floor_allowance: A hand may sink this deep into a box floor before it counts as a
            collision, m: the guarded approach stops on the floor by force. This holds for
            the forearm too, which lies level with a top-down grasp. Allowing only the fingers
            was tried: low grasps went to tilted hands and succeeded no more often (25 seeds,
            33% against 36% at 2.2-3 cm above the floor), and fewer of them were feasible.
    """

    position_tolerance: float = 1e-3
    rotation_tolerance: float = float(np.deg2rad(1.0))
    max_iterations: int = 80
    stall_iterations: int = 12
    restarts: int = 4
    orientation_cost: float = 0.5
    lm_damping: float = 0.05
    solver: str = "daqp"
    wall: float = 0.01
    table_overhang: float = 0.05
    table_thickness: float = 0.04
    clearance: float = 0.0
    floor_allowance: float = 0.01

    def __post_init__(self) -> None:
        if not (self.position_tolerance > 0 and self.rotation_tolerance > 0):
            raise InputError(f"IK tolerances must be positive, got {self!r}")
        if self.max_iterations < 1 or self.stall_iterations < 1 or self.restarts < 0:
            raise InputError(
                f"max_iterations, stall_iterations >= 1 and restarts >= 0, got {self!r}"
            )
        if self.orientation_cost < 0 or self.lm_damping < 0:
            raise InputError(f"orientation_cost and lm_damping must be >= 0, got {self!r}")
        if not 0.002 <= self.wall <= 0.05 or self.table_thickness <= 0 or self.table_overhang < 0:
            raise InputError(f"box wall 2-50 mm, table sizes positive, got {self!r}")
        if self.clearance < 0 or self.floor_allowance < 0:
            raise InputError(f"clearance and floor_allowance must be >= 0 m, got {self!r}")


@dataclass(frozen=True)
class IKResult:
    """One inverse kinematics solution.

    Attributes:
        q: (8,) joint positions, rad, shoulder to wrist; the best found even on failure.
        success: Both errors within tolerance, joints within their limits.
        position_error_m: TCP position error at ``q``, m.
        rotation_error_rad: TCP rotation error at ``q``, rad.
        arm: The arm it was solved for.
        T_robot_tcp: The target actually solved (the 180° turned one when ``flipped``).
        flipped: The target was turned 180° about its z axis (``solve_ik(symmetric=True)``).
        iterations: mink steps over all seeds tried.
        reason: Why it failed, for messages; None on success.
        contacts: What the solution collides with (checked with ``avoid_collisions`` only).
    """

    q: NDArray[np.float64]
    success: bool
    position_error_m: float
    rotation_error_rad: float
    arm: Arm
    T_robot_tcp: SE3
    flipped: bool = False
    iterations: int = 0
    reason: str | None = None
    contacts: tuple[Contact, ...] = ()


@dataclass(frozen=True)
class Contact:
    """Two geoms of the robot's self-model that touch or overlap.

    Attributes:
        geom1: The checked arm's geom (link or hand part).
        geom2: What it touches: the robot's body, the other arm, or ``known/<box>/<part>``.
        distance: Signed distance, m; negative = overlap.
    """

    geom1: str
    geom2: str
    distance: float

    def __str__(self) -> str:
        return f"{self.geom1} vs {self.geom2} ({self.distance * 1000:.1f} mm)"


@dataclass(frozen=True)
class RigidGeom:
    """A collision primitive that is rigid in the TCP frame (open hand, last wrist link).

    Attributes:
        name: Geom name in the robot model.
        shape: "box" (half sizes), "capsule" or "cylinder" (radius, half-length along z),
            "sphere" (radius).
        size: MuJoCo size, m.
        T_tcp_geom: Pose of the primitive in the TCP frame.
    """

    name: str
    shape: str
    size: tuple[float, ...]
    T_tcp_geom: SE3

    def contains(self, points_tcp: NDArray[np.float64], margin: float = 0.0) -> NDArray[np.bool_]:
        """(N,) mask of points (N, 3), TCP frame, m, inside the primitive grown by ``margin``."""
        R = self.T_tcp_geom.rotation()
        p = (points_tcp - self.T_tcp_geom.translation) @ R
        a = self.size
        out: NDArray[np.bool_]
        if self.shape == "box":
            out = np.all(np.abs(p) <= np.asarray(a[:3]) + margin, axis=1)
        elif self.shape == "capsule":
            z = np.clip(p[:, 2], -a[1], a[1])
            out = np.hypot(np.hypot(p[:, 0], p[:, 1]), p[:, 2] - z) <= a[0] + margin
        elif self.shape == "cylinder":
            radial = np.hypot(p[:, 0], p[:, 1]) <= a[0] + margin
            out = radial & (np.abs(p[:, 2]) <= a[1] + margin)
        else:
            out = np.linalg.norm(p, axis=1) <= a[0] + margin
        return out

    @property
    def radius(self) -> float:
        """Radius of a sphere around the primitive's centre that holds it, m."""
        a = self.size
        if self.shape == "box":
            return float(np.linalg.norm(a[:3]))
        if self.shape in ("capsule", "cylinder"):
            return float(a[0] + a[1])
        return float(a[0])


_SHAPE_NAMES = {
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
}


@dataclass
class _ArmIK:
    """The per-arm IK model (only this arm's 8 joints move) and its mink objects."""

    model: mujoco.MjModel
    configuration: mink.Configuration
    task: mink.FrameTask
    limits: list[mink.ConfigurationLimit]
    site_id: int
    lower: NDArray[np.float64]  # (8,) rad, -inf for continuous joints
    upper: NDArray[np.float64]
    continuous: NDArray[np.bool_]
    library_q: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 8)))
    library_p: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    library_rot: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3, 3)))
    base: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    reach: float = np.inf


class ArmKinematics:
    """ARMAR-6's arms as the robot knows them: FK, IK (mink) and collision checks.

    Args:
        boxes: Known boxes by name (e.g. ``{"source_box": ..., "target_box": ...}``), robot
            frame; each becomes a floor, four walls and a table top in the collision model.
        config: IK and collision settings.
    """

    def __init__(
        self, boxes: Mapping[str, BoxSpec] | None = None, *, config: KinematicsConfig | None = None
    ) -> None:
        self.config = config if config is not None else KinematicsConfig()
        # Contacts are found up to this distance, so queries can ask for extra clearance.
        self._margin = self.config.clearance + MAX_EXTRA_CLEARANCE
        self.boxes: dict[str, BoxSpec] = dict(boxes or {})
        for name, box in self.boxes.items():
            if not isinstance(box, BoxSpec):
                raise InputError(f"box {name!r} must be a BoxSpec, got {type(box).__name__}")
        base = _robot_only_spec()
        self._ik: dict[Arm, _ArmIK] = {arm: self._build_arm_ik(base, arm) for arm in ARMS}
        self._rigid: dict[Arm, list[RigidGeom]] = {}
        self._build_collision_model(base)
        home = _armar.LAYOUT.home_pose()
        self._home = {
            arm: np.array([home[n] for n in _armar.LAYOUT.arm_joints(arm)]) for arm in ARMS
        }
        rng = np.random.default_rng(0)
        for arm in ARMS:
            self._init_seeds_and_reach(arm, rng)

    def __repr__(self) -> str:
        return f"ArmKinematics(boxes={sorted(self.boxes)}, config={self.config!r})"

    # --- model construction -------------------------------------------------------------------

    def _build_arm_ik(self, base: mujoco.MjSpec, arm: Arm) -> _ArmIK:
        spec = base.copy()
        keep = set(_armar.LAYOUT.arm_joints(arm))
        for joint in list(spec.joints):
            if joint.name not in keep:
                spec.delete(joint)
        model = spec.compile()
        names = _armar.LAYOUT.arm_joints(arm)
        order = [model.joint(n).qposadr[0] for n in names]
        if order != list(range(N_ARM_JOINTS)):
            raise InputError(f"unexpected joint order in the {arm} arm's IK model: {order}")
        limited = model.jnt_limited.astype(bool)
        lower = np.where(limited, model.jnt_range[:, 0], -np.inf)
        upper = np.where(limited, model.jnt_range[:, 1], np.inf)
        site = _armar.LAYOUT.tcp_site(arm)
        task = mink.FrameTask(
            site,
            "site",
            position_cost=1.0,
            orientation_cost=self.config.orientation_cost,
            lm_damping=self.config.lm_damping,
        )
        return _ArmIK(
            model=model,
            configuration=mink.Configuration(model),
            task=task,
            limits=[mink.ConfigurationLimit(model)],
            site_id=model.site(site).id,
            lower=lower,
            upper=upper,
            continuous=~limited,
        )

    def _build_collision_model(self, base: mujoco.MjSpec) -> None:
        spec = base.copy()
        keep = set(_armar.LAYOUT.arm_joints("right")) | set(_armar.LAYOUT.arm_joints("left"))
        for joint in list(spec.joints):
            if joint.name not in keep:
                spec.delete(joint)
        c = self.config
        for name, box in self.boxes.items():
            _add_known_box(spec, name, box, c, self._margin)
        arm_geoms = {arm: _arm_geoms(spec, arm) for arm in ARMS}
        for arm in ARMS:
            self._add_ghost_hand(spec, arm, arm_geoms[arm]["rigid"])
        body_geoms = [g.name for g in spec.geoms if _body_of(spec, g) in _BODY_PARTS and g.contype]
        pairs: set[tuple[str, str]] = set()
        sides: tuple[tuple[Arm, Arm], ...] = (("right", "left"), ("left", "right"))
        for arm, other in sides:
            distal = arm_geoms[arm]["distal"]
            for g1 in distal:
                for g2 in body_geoms + arm_geoms[other]["distal"] + arm_geoms[other]["proximal"]:
                    pairs.add((min(g1, g2), max(g1, g2)))
        # MuJoCo never collides two bodies without degrees of freedom (a mocap ghost and a box):
        # explicit pairs make it.
        obstacles = [g.name for g in spec.geoms if g.name.startswith(_OBSTACLE_PREFIX)]
        for arm in ARMS:
            for g1 in arm_geoms[arm]["rigid"]:
                for g2 in obstacles:
                    pairs.add((f"{_GHOST_PREFIX}{arm}/{g1}", g2))
        for g1, g2 in sorted(pairs):
            spec.add_pair(geomname1=g1, geomname2=g2, margin=self._margin)
        self._cmodel = spec.compile()
        self._cdata = mujoco.MjData(self._cmodel)
        m = self._cmodel
        self._c_qadr = {
            arm: np.array([m.joint(n).qposadr[0] for n in _armar.LAYOUT.arm_joints(arm)])
            for arm in ARMS
        }
        # Which geoms move with each arm (the arm's links from the clavicle on and its hand).
        self._c_arm_geom = {arm: np.zeros(m.ngeom, dtype=bool) for arm in ARMS}
        self._c_arm_geom_open = {arm: np.zeros(m.ngeom, dtype=bool) for arm in ARMS}
        for arm in ARMS:
            for g in arm_geoms[arm]["all"]:
                self._c_arm_geom[arm][m.geom(g).id] = True
                if g not in arm_geoms[arm]["fingers"]:
                    self._c_arm_geom_open[arm][m.geom(g).id] = True
        self._c_known = np.array(
            [(m.geom(g).name or "").startswith(_OBSTACLE_PREFIX) for g in range(m.ngeom)]
        )
        self._c_floor = np.zeros(m.ngeom, dtype=bool)
        for name in self.boxes:
            self._c_floor[m.geom(f"{_OBSTACLE_PREFIX}{name}/floor").id] = True
        self._c_ghost = {arm: np.zeros(m.ngeom, dtype=bool) for arm in ARMS}
        self._c_ghost_mocap = {}
        for arm in ARMS:
            body = m.body(f"{_GHOST_PREFIX}{arm}")
            self._c_ghost[arm][m.geom_bodyid == body.id] = True
            self._c_ghost_mocap[arm] = int(m.body_mocapid[body.id])
        self._park_ghosts()

    def _add_ghost_hand(self, spec: mujoco.MjSpec, arm: Arm, rigid: list[str]) -> None:
        """A mocap copy of the hand and last wrist link, in the TCP's frame, that touches only
        the known obstacles: their collisions depend on the TCP pose alone, not on the arm."""
        ik = self._ik[arm]
        m = ik.model
        data = mujoco.MjData(m)
        data.qpos[:] = 0.0
        mujoco.mj_kinematics(m, data)
        T_world_tcp = SE3.from_rotation_and_translation(
            data.site_xmat[ik.site_id].reshape(3, 3), data.site_xpos[ik.site_id]
        )
        T_tcp_world = T_world_tcp.inverse()
        ghost = spec.worldbody.add_body(name=f"{_GHOST_PREFIX}{arm}", mocap=True)
        for name in rigid:
            g = m.geom(name).id
            T_world_geom = SE3.from_rotation_and_translation(
                data.geom_xmat[g].reshape(3, 3), data.geom_xpos[g]
            )
            T_tcp_geom = T_tcp_world @ T_world_geom
            self._rigid.setdefault(arm, []).append(
                RigidGeom(
                    name=name,
                    shape=_SHAPE_NAMES.get(int(m.geom_type[g]), "sphere"),
                    size=tuple(float(v) for v in m.geom_size[g]),
                    T_tcp_geom=T_tcp_geom,
                )
            )
            ghost.add_geom(
                name=f"{_GHOST_PREFIX}{arm}/{name}",
                type=m.geom_type[g],
                size=m.geom_size[g].tolist(),
                pos=T_tcp_geom.translation.tolist(),
                quat=T_tcp_geom.wxyz.tolist(),
                contype=_GHOST_CONTYPE,
                conaffinity=_GHOST_CONAFFINITY,
                margin=self._margin,
                group=4,
            )

    def _park_ghosts(self) -> None:
        for arm in ARMS:
            self._cdata.mocap_pos[self._c_ghost_mocap[arm]] = [0.0, 0.0, -10.0]

    def _init_seeds_and_reach(self, arm: Arm, rng: np.random.Generator) -> None:
        """A library of random configurations with their TCP poses (restarts start from the
        ones whose TCP is nearest the target) and the arm's reach from its shoulder."""
        ik = self._ik[arm]
        lo = np.where(ik.continuous, -np.pi, ik.lower)
        hi = np.where(ik.continuous, np.pi, ik.upper)
        data = mujoco.MjData(ik.model)
        shoulder = ik.model.body(_armar.LAYOUT.arm_bodies(arm)[1]).id
        mujoco.mj_kinematics(ik.model, data)
        ik.base = data.xpos[shoulder].copy()
        qs = rng.uniform(lo, hi, size=(_LIBRARY_SIZE, N_ARM_JOINTS))
        ps = np.empty((_LIBRARY_SIZE, 3))
        Rs = np.empty((_LIBRARY_SIZE, 3, 3))
        for k, q in enumerate(qs):
            data.qpos[:] = q
            mujoco.mj_kinematics(ik.model, data)
            ps[k] = data.site_xpos[ik.site_id]
            Rs[k] = data.site_xmat[ik.site_id].reshape(3, 3)
        ik.library_q, ik.library_p, ik.library_rot = qs, ps, Rs
        # Farthest the TCP gets from the shoulder: a cheap first test that rejects far targets.
        ik.reach = float(np.max(np.linalg.norm(ps - ik.base, axis=1))) * 1.05

    def _restart_seeds(
        self, ik: _ArmIK, p_target: NDArray[np.float64], R_target: NDArray[np.float64], n: int
    ) -> list[NDArray[np.float64]]:
        """Home, then the library configurations whose TCP pose is nearest the target."""
        if n <= 0:
            return []
        arm: Arm = "right" if ik is self._ik["right"] else "left"
        cos = (np.einsum("kij,ij->k", ik.library_rot, R_target) - 1.0) / 2.0
        angle = np.arccos(np.clip(cos, -1.0, 1.0))
        d = np.linalg.norm(ik.library_p - p_target, axis=1) + _SEED_M_PER_RAD * angle
        nearest = np.argsort(d)[: n - 1]
        return [self._home[arm].copy(), *(ik.library_q[i].copy() for i in nearest)]

    # --- queries ------------------------------------------------------------------------------

    def joint_names(self, arm: Arm) -> tuple[str, ...]:
        """The 8 joint names of ``arm`` in the simulator's unprefixed naming."""
        return _armar.LAYOUT.arm_joints(_check_arm(arm))

    def joint_limits(self, arm: Arm) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(lower, upper), each (8,), rad; ±inf for the joints that turn without limit."""
        ik = self._ik[_check_arm(arm)]
        return ik.lower.copy(), ik.upper.copy()

    def rigid_hand_geoms(self, arm: Arm) -> tuple[RigidGeom, ...]:
        """The open hand's and last wrist link's collision primitives in the TCP frame."""
        return tuple(self._rigid[_check_arm(arm)])

    def body_spheres(
        self, q: Mapping[Arm, ArrayLike], *, margin: float = 0.02
    ) -> NDArray[np.float64]:
        """(K, 4) spheres (centre, m, robot frame; radius, m) that cover both arms and hands
        at joint positions ``q`` (arm -> (8,) rad; a missing arm is at home), each collision
        primitive grown by ``margin``: the robot's self-model for the camera's self filter.

        A box or capsule is covered by spheres along its longest axis, spaced no wider than
        their cross-section, so the cover overshoots the primitive by little.
        """
        if not (np.isfinite(margin) and margin >= 0):
            raise InputError(f"margin must be >= 0 m, got {margin}")
        m, d = self._cmodel, self._cdata
        for arm in ARMS:
            d.qpos[self._c_qadr[arm]] = _q8(q[arm]) if arm in q else self._home[arm]
        mujoco.mj_kinematics(m, d)
        out: list[NDArray[np.float64]] = []
        for g in np.flatnonzero(self._c_arm_geom["right"] | self._c_arm_geom["left"]):
            c, R, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
            t = int(m.geom_type[g])
            if t == mujoco.mjtGeom.mjGEOM_SPHERE:
                out.append(np.array([[*c, size[0] + margin]]))
                continue
            if t == mujoco.mjtGeom.mjGEOM_BOX:
                axis = int(np.argmax(size[:3]))
                half = float(size[axis])
                rho = float(np.linalg.norm(np.delete(size[:3], axis)))
            elif t in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
                axis, half, rho = 2, float(size[1]), float(size[0])
            else:  # anything else: its bounding sphere
                out.append(np.array([[*c, float(m.geom_rbound[g]) + margin]]))
                continue
            n = max(1, int(np.ceil(2 * half / max(rho, 1e-3))) + 1)
            step = 2 * half / (n - 1) if n > 1 else 0.0
            offsets = np.linspace(-half, half, n) if n > 1 else np.zeros(1)
            centres = c + np.outer(offsets, R[:, axis])
            radius = float(np.hypot(rho, step / 2)) + margin
            out.append(np.column_stack([centres, np.full(n, radius)]))
        return np.concatenate(out) if out else np.zeros((0, 4))

    def park(self, arm: Arm) -> NDArray[np.float64]:
        """(8,) joint positions of the park pose, rad: the arm hanging down beside the body,
        out of the other arm's way between the boxes and out of the head camera's view."""
        ik = self._ik[_check_arm(arm)]
        return np.clip(np.zeros(N_ARM_JOINTS), ik.lower, ik.upper)

    def home(self, arm: Arm) -> NDArray[np.float64]:
        """(8,) joint positions of the home pose, rad."""
        return self._home[_check_arm(arm)].copy()

    def box_under(self, p: ArrayLike) -> BoxSpec | None:
        """The known box whose footprint holds the point ``p`` (3,), robot frame, if any."""
        p = np.asarray(p, dtype=np.float64)
        for box in self.boxes.values():
            if box.contains(np.array([[p[0], p[1], box.center[2]]]))[0]:
                return box
        return None

    def fk(self, arm: Arm, q: ArrayLike) -> SE3:
        """TCP pose of ``arm`` at joint positions ``q`` (8,), rad, robot frame."""
        ik = self._ik[_check_arm(arm)]
        cfg = ik.configuration
        cfg.update(_q8(q))
        return SE3.from_rotation_and_translation(
            cfg.data.site_xmat[ik.site_id].reshape(3, 3), cfg.data.site_xpos[ik.site_id]
        )

    def within_limits(self, arm: Arm, q: ArrayLike, tol: float = 1e-6) -> bool:
        ik = self._ik[_check_arm(arm)]
        qq = _q8(q)
        return bool(np.all(qq >= ik.lower - tol) and np.all(qq <= ik.upper + tol))

    def solve_ik(
        self,
        arm: Arm,
        T_robot_tcp_target: SE3,
        *,
        q_seed: ArrayLike,
        symmetric: bool = False,
        restarts: int | None = None,
        avoid_collisions: bool = False,
        q_other: ArrayLike | None = None,
    ) -> IKResult:
        """Joint positions that put ``arm``'s TCP at ``T_robot_tcp_target``, within joint limits.

        mink's frame task on the TCP site with the joint-limit constraint, iterated to
        convergence from ``q_seed``; if that seed does not converge, from the home pose and
        then seeded random configurations (``restarts`` in all). Joints that turn without
        limit are wrapped to the turn nearest ``q_seed``.

        Args:
            arm: "right" or "left".
            T_robot_tcp_target: Wanted TCP pose, robot frame.
            q_seed: (8,) start, rad (usually the current joint positions).
            symmetric: The target may also be turned 180° about its z (approach) axis, as a
                grasp whose closing direction has no sign; both are solved and the better
                (success first, then collision-free, then the smaller joint motion from
                ``q_seed``) returned.
            restarts: Extra seeds after ``q_seed``; default ``config.restarts``.
            avoid_collisions: Keep trying seeds while a solution collides (``collisions``);
                the result's ``contacts`` lists what the returned solution touches.
            q_other: (8,) the other arm's joint positions for the collision check (default home).
        """
        arm = _check_arm(arm)
        seed = _q8(q_seed)
        other = None if q_other is None else _q8(q_other)
        targets = [(T_robot_tcp_target, False)]
        if symmetric:
            T_flip = SE3.from_rotation_and_translation(
                T_robot_tcp_target.rotation() @ R_FLIP_Z, T_robot_tcp_target.translation
            )
            targets.append((T_flip, True))
        # From q_seed alone first (usually enough, and cheap); restarts only if that fails.
        results = [
            self._solve(arm, T, seed, 0, flipped, avoid_collisions, other) for T, flipped in targets
        ]
        best = min(results, key=lambda r: _rank(r, seed))
        n_extra = self.config.restarts if restarts is None else restarts
        if (best.success and not best.contacts) or n_extra <= 0:
            return best
        results += [
            self._solve(arm, T, seed, n_extra, flipped, avoid_collisions, other, skip_seed=True)
            for T, flipped in targets
        ]
        return min(results, key=lambda r: _rank(r, seed))

    def _solve(
        self,
        arm: Arm,
        T_target: SE3,
        q_seed: NDArray[np.float64],
        restarts: int | None,
        flipped: bool,
        avoid_collisions: bool,
        q_other: NDArray[np.float64] | None,
        skip_seed: bool = False,
    ) -> IKResult:
        c = self.config
        ik = self._ik[arm]
        p_target = T_target.translation
        R_target = T_target.rotation()
        distance = float(np.linalg.norm(p_target - ik.base))
        if distance > ik.reach:
            return IKResult(
                q=q_seed.copy(),
                success=False,
                position_error_m=distance - ik.reach,
                rotation_error_rad=0.0,
                arm=arm,
                T_robot_tcp=T_target,
                flipped=flipped,
                reason=(
                    f"target is {distance:.2f} m from the {arm} shoulder, beyond the arm's "
                    f"reach of {ik.reach:.2f} m"
                ),
            )
        ik.task.set_target(mink.SE3(np.asarray(T_target.wxyz_xyz, dtype=np.float64).copy()))
        n_extra = c.restarts if restarts is None else restarts
        seeds = [] if skip_seed else [np.clip(q_seed, ik.lower, ik.upper)]
        seeds += self._restart_seeds(ik, p_target, R_target, n_extra)
        best: IKResult | None = None
        total = 0
        for k, q0 in enumerate(seeds):
            q, ep, er, n = self._iterate(ik, q0, p_target, R_target)
            total += n
            q = _wrap_near(q, q_seed, ik.continuous)
            ok = bool(ep <= c.position_tolerance and er <= c.rotation_tolerance)
            ok = ok and self.within_limits(arm, q, tol=1e-4)
            contacts: tuple[Contact, ...] = ()
            if ok and avoid_collisions:
                contacts = self.collisions(arm, q, q_other=q_other)
            reason = None
            if not ok:
                reason = (
                    f"no IK solution for the {arm} arm: best has {ep * 1000:.1f} mm and "
                    f"{np.rad2deg(er):.1f}° error (tolerance {c.position_tolerance * 1000:.1f} "
                    f"mm, {np.rad2deg(c.rotation_tolerance):.1f}°)"
                )
            result = IKResult(q, ok, ep, er, arm, T_target, flipped, total, reason, contacts)
            if best is None or _rank(result, q_seed) < _rank(best, q_seed):
                best = result
            # Avoiding collisions, a restart's solution may sit on another branch far from
            # q_seed: try them all and keep the nearest collision-free one.
            if ok and not contacts and (not avoid_collisions or (k == 0 and not skip_seed)):
                break
        assert best is not None
        return replace(best, iterations=total)

    def _iterate(
        self,
        ik: _ArmIK,
        q0: NDArray[np.float64],
        p_target: NDArray[np.float64],
        R_target: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], float, float, int]:
        c = self.config
        cfg = ik.configuration
        cfg.update(q0.copy())
        best_err = np.inf
        since_best = 0
        ep = er = np.inf
        n = 0
        for n in range(1, c.max_iterations + 1):
            ep, er = _pose_errors(cfg.data, ik.site_id, p_target, R_target)
            if ep <= c.position_tolerance and er <= c.rotation_tolerance:
                return cfg.q.copy(), ep, er, n - 1
            err = ep + 0.1 * er
            if err < 0.99 * best_err:
                best_err, since_best = err, 0
            else:
                since_best += 1
                if since_best >= c.stall_iterations:
                    break
            try:
                v = mink.solve_ik(cfg, [ik.task], 1.0, c.solver, damping=1e-6, limits=ik.limits)
            except mink.NoSolutionFound:
                break
            cfg.integrate_inplace(v, 1.0)
        ep, er = _pose_errors(cfg.data, ik.site_id, p_target, R_target)
        return cfg.q.copy(), ep, er, n

    def collisions(
        self,
        arm: Arm,
        q: ArrayLike,
        *,
        q_other: ArrayLike | None = None,
        hand_closed: bool = False,
        tolerance: float = 0.0,
        clearance: float = 0.0,
    ) -> tuple[Contact, ...]:
        """Contacts of ``arm`` at ``q`` (8,) with the robot's body, the other arm (at
        ``q_other``, default home) and the known boxes and tables; empty when free.

        Box floors count only past ``config.floor_allowance`` of overlap.

        Args:
            hand_closed: The fingers are closed (around an object): the model's open fingers
                and thumb do not count.
            tolerance: Overlaps with the known boxes and tables shallower than this do not
                count, m (a hand pushed off its planned pose by contact; the wrist sensor
                guards real contact), box floors this much more than their own allowance.
                Contacts with the robot itself always count.
            clearance: Extra distance, m (up to ``MAX_EXTRA_CLEARANCE``), below which geoms
                count as colliding: room for a moving arm's tracking error.
        """
        arm = _check_arm(arm)
        other: Arm = "left" if arm == "right" else "right"
        m, d = self._cmodel, self._cdata
        d.qpos[self._c_qadr[arm]] = _q8(q)
        d.qpos[self._c_qadr[other]] = self._home[other] if q_other is None else _q8(q_other)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        mine = self._c_arm_geom_open[arm] if hand_closed else self._c_arm_geom[arm]
        return self._contacts(mine, tolerance, clearance)

    def hand_collisions(self, arm: Arm, T_robot_tcp: SE3) -> tuple[Contact, ...]:
        """Contacts of ``arm``'s open hand and last wrist link, put at ``T_robot_tcp``, with the
        known boxes and tables; needs no IK (these parts are rigid in the TCP frame).

        Any pose with contacts here collides whatever the arm's joints: a cheap first test.
        """
        arm = _check_arm(arm)
        m, d = self._cmodel, self._cdata
        mocap = self._c_ghost_mocap[arm]
        d.mocap_pos[mocap] = T_robot_tcp.translation
        d.mocap_quat[mocap] = T_robot_tcp.wxyz
        try:
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            return self._contacts(self._c_ghost[arm])
        finally:
            self._park_ghosts()

    def hand_sweep_collisions(
        self, arm: Arm, T_robot_tcp: SE3, *, top_z: float, step: float = 0.01
    ) -> tuple[float, tuple[Contact, ...]] | None:
        """(height above ``T_robot_tcp``, contacts) where ``arm``'s open hand, moved straight
        down from TCP height ``top_z`` to ``T_robot_tcp``, first meets a known box or table;
        None when the way down is clear. Endpoints alone miss a hand that straddles a wall.
        """
        R = T_robot_tcp.rotation()
        p = T_robot_tcp.translation
        span = max(float(top_z - p[2]), 0.0)
        for h in np.append(np.arange(0.0, span, step), span):
            T = SE3.from_rotation_and_translation(R, p + np.array([0.0, 0.0, h]))
            hits = self.hand_collisions(arm, T)
            if hits:
                return float(h), hits
        return None

    def _contacts(
        self, mine: NDArray[np.bool_], tolerance: float = 0.0, clearance: float = 0.0
    ) -> tuple[Contact, ...]:
        if not 0.0 <= clearance <= MAX_EXTRA_CLEARANCE:
            raise InputError(f"clearance must be 0-{MAX_EXTRA_CLEARANCE} m, got {clearance}")
        m, d = self._cmodel, self._cdata
        out = []
        for k in range(d.ncon):
            con = d.contact[k]
            g1, g2 = int(con.geom1), int(con.geom2)
            if not (mine[g1] or mine[g2]):
                continue
            dist = float(con.dist)
            slack = tolerance if (self._c_known[g1] or self._c_known[g2]) else 0.0
            floor = self._c_floor[g1] or self._c_floor[g2]
            if floor and dist > -self.config.floor_allowance - slack:
                continue  # the floor's own allowance, and the tolerance on top of it
            if dist >= self.config.clearance + clearance - slack:
                continue
            if not mine[g1]:
                g1, g2 = g2, g1
            name1 = m.geom(g1).name
            if name1.startswith(_GHOST_PREFIX):
                name1 = name1.split("/", 2)[2]
            out.append(Contact(name1, m.geom(g2).name, dist))
        return tuple(out)

    def in_collision(self, arm: Arm, q: ArrayLike, *, q_other: ArrayLike | None = None) -> bool:
        """Whether ``arm`` at ``q`` collides (see :meth:`collisions`)."""
        return bool(self.collisions(arm, q, q_other=q_other))

    def segment_free(
        self,
        arm: Arm,
        q_from: ArrayLike,
        q_to: ArrayLike,
        *,
        q_other: ArrayLike | None = None,
        resolution: float = 0.03,
        hand_closed: bool = False,
        tolerance: float = 0.0,
        clearance: float = 0.0,
        ends: tuple[NDArray[np.float64], ...] = (),
    ) -> bool:
        """Whether the straight joint-space segment is collision-free, checked every
        ``resolution`` rad (largest joint step); see :meth:`collisions` for the options.
        Within ``_END_ZONE`` rad of any configuration in ``ends`` no clearance is asked."""
        a, b = _q8(q_from), _q8(q_to)
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
        for k in range(1, n + 1):
            q = a + (k / n) * (b - a)
            near_end = any(np.max(np.abs(q - e)) < _END_ZONE for e in ends)
            if self.collisions(
                arm,
                q,
                q_other=q_other,
                hand_closed=hand_closed,
                tolerance=tolerance,
                clearance=0.0 if near_end else clearance,
            ):
                return False
        return True

    def plan_joint_path(
        self,
        arm: Arm,
        q_from: ArrayLike,
        q_to: ArrayLike,
        *,
        q_other: ArrayLike | None = None,
        max_iterations: int = 2000,
        seed: int = 0,
        hand_closed: bool = False,
        tolerance: float = 0.0,
        clearance: float = 0.0,
    ) -> NDArray[np.float64] | None:
        """A collision-free joint path (K, 8), rad, from ``q_from`` to ``q_to``, or None.

        The straight joint-space segment if it is free; else RRT-connect within the joint
        limits (continuous joints within a turn of the end points), shortcut afterwards.
        Seeded, so the same query gives the same path. ``hand_closed``, ``tolerance`` and
        ``clearance`` as for :meth:`collisions`; the clearance is not asked near the end points
        (which may sit close to a box by design).
        """
        arm = _check_arm(arm)
        a, b = _q8(q_from), _q8(q_to)

        def free(u: NDArray[np.float64], v: NDArray[np.float64]) -> bool:
            return self.segment_free(
                arm,
                u,
                v,
                q_other=q_other,
                hand_closed=hand_closed,
                tolerance=tolerance,
                clearance=clearance,
                ends=(a, b),
            )

        if self.collisions(arm, b, q_other=q_other, hand_closed=hand_closed, tolerance=tolerance):
            return None
        if free(a, b):
            return np.stack([a, b])
        ik = self._ik[arm]
        lo = np.where(ik.continuous, np.minimum(a, b) - np.pi, ik.lower)
        hi = np.where(ik.continuous, np.maximum(a, b) + np.pi, ik.upper)
        rng = np.random.default_rng(seed)
        path = _rrt_connect(a, b, free, lo, hi, rng, max_iterations)
        if path is None:
            return None
        return _shortcut(path, free, rng)


# --- helpers ------------------------------------------------------------------------------------


def _rank(r: IKResult, seed: NDArray[np.float64]) -> tuple[int, float]:
    """Sort key of IK results: converged, then collision-free, then least joint motion."""
    if not r.success:
        return (2, r.position_error_m + 0.1 * r.rotation_error_rad)
    return (1 if r.contacts else 0, float(np.linalg.norm(r.q - seed)))


_RRT_STEP = 0.25  # rad, largest joint change of one tree extension
_END_ZONE = 0.15  # rad: a path's clearance is not asked this close to its end points


def _rrt_connect(
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    free: Callable[[NDArray[np.float64], NDArray[np.float64]], bool],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    rng: np.random.Generator,
    max_iterations: int,
) -> list[NDArray[np.float64]] | None:
    """RRT-connect (Kuffner and LaValle 2000) in joint space; ``free(u, v)`` checks a segment."""
    trees: list[tuple[list[NDArray[np.float64]], list[int]]] = [([start], [-1]), ([goal], [-1])]

    def extend(
        tree: tuple[list[NDArray[np.float64]], list[int]], target: NDArray[np.float64]
    ) -> int:
        nodes, parents = tree
        k = int(np.argmin([np.max(np.abs(n - target)) for n in nodes]))
        near = nodes[k]
        step = target - near
        dist = float(np.max(np.abs(step)))
        new = target if dist <= _RRT_STEP else near + step * (_RRT_STEP / dist)
        if not free(near, new):
            return -1
        nodes.append(new)
        parents.append(k)
        return len(nodes) - 1

    def branch(
        tree: tuple[list[NDArray[np.float64]], list[int]], k: int
    ) -> list[NDArray[np.float64]]:
        nodes, parents = tree
        out = []
        while k >= 0:
            out.append(nodes[k])
            k = parents[k]
        return out

    for _ in range(max_iterations):
        sample = rng.uniform(lo, hi)
        k_new = extend(trees[0], sample)
        if k_new >= 0:
            target = trees[0][0][k_new]
            while True:  # connect the other tree towards the new node
                k_other = extend(trees[1], target)
                if k_other < 0:
                    break
                if np.max(np.abs(trees[1][0][k_other] - target)) < 1e-9:
                    first, second = branch(trees[0], k_new), branch(trees[1], k_other)
                    path = first[::-1] + second[1:]
                    if np.max(np.abs(path[0] - start)) > 1e-9:
                        path = path[::-1]
                    return path
        trees.reverse()
    return None


def _shortcut(
    path: list[NDArray[np.float64]],
    free: Callable[[NDArray[np.float64], NDArray[np.float64]], bool],
    rng: np.random.Generator,
    attempts: int = 60,
) -> NDArray[np.float64]:
    """Shorten a path: greedily jump to the farthest waypoint a free straight segment reaches,
    then try random shortcuts between points on the segments."""
    pts = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not free(path[i], path[j]):
            j -= 1
        pts.append(path[j])
        i = j
    for _ in range(attempts):
        if len(pts) <= 2:
            break
        i, j = sorted(rng.choice(len(pts) - 1, size=2, replace=False))
        if j <= i:
            continue
        # Points part-way along segments i and j (not only waypoints) give shorter cuts.
        a = pts[i] + rng.uniform() * (pts[i + 1] - pts[i])
        b = pts[j] + rng.uniform() * (pts[j + 1] - pts[j])
        # The pieces kept of segments i and j are re-checked too: checks are discrete.
        if free(a, b) and free(pts[i], a) and free(b, pts[j + 1]):
            pts = [*pts[: i + 1], a, b, *pts[j + 1 :]]
    return np.asarray(pts)


def _check_arm(arm: str) -> Arm:
    if arm not in ARMS:
        raise InputError(f"arm must be 'right' or 'left', got {arm!r}")
    return arm


def _q8(q: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(q, dtype=np.float64).reshape(-1)
    if a.shape != (N_ARM_JOINTS,) or not np.all(np.isfinite(a)):
        raise InputError(f"arm joint positions must be 8 finite values (rad), got {a!r}")
    return a


def _wrap_near(
    q: NDArray[np.float64], ref: NDArray[np.float64], continuous: NDArray[np.bool_]
) -> NDArray[np.float64]:
    out = q.copy()
    d = q[continuous] - ref[continuous]
    out[continuous] = ref[continuous] + (d + np.pi) % (2 * np.pi) - np.pi
    return out


def _pose_errors(
    data: mujoco.MjData, site: int, p_target: NDArray[np.float64], R_target: NDArray[np.float64]
) -> tuple[float, float]:
    ep = float(np.linalg.norm(data.site_xpos[site] - p_target))
    R = data.site_xmat[site].reshape(3, 3)
    cos = (np.trace(R_target.T @ R) - 1.0) / 2.0
    return ep, float(np.arccos(np.clip(cos, -1.0, 1.0)))


def rotation_angle(R_a: NDArray[np.float64], R_b: NDArray[np.float64]) -> float:
    """Angle, rad, of the rotation between two (3, 3) rotation matrices."""
    cos = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _robot_only_spec() -> mujoco.MjSpec:
    """ARMAR-6 with collision primitives only: visual meshes, servos, sensors and keys gone."""
    spec = _armar.armar6_spec(physics=None)
    for geom in spec.geoms:
        if geom.contype == 0 and geom.conaffinity == 0:
            # Turning visual geoms into specks is much cheaper than deleting them from a spec.
            geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
            geom.size = [1e-3, 0.0, 0.0]
            geom.fromto = [np.nan] * 6
            geom.meshname = ""
    for group in (spec.meshes, spec.actuators, spec.sensors, spec.tendons, spec.keys):
        for element in list(group):
            spec.delete(element)
    return spec


def _body_of(spec: mujoco.MjSpec, geom: mujoco.MjsGeom) -> str:
    name: str = geom.parent.name
    return name


def _arm_geoms(spec: mujoco.MjSpec, arm: Arm) -> dict[str, list[str]]:
    """Colliding geoms of ``arm``: distal (forearm and hand), proximal (upper arm), all, and
    rigid (the hand, fingers open, and the last wrist link: fixed in the TCP frame), and the
    fingers and thumb alone."""
    hand_prefix = _armar.LAYOUT.hand_prefix(arm)
    distal_bodies = {f"{arm}_arm_{k}" for k in _DISTAL_LINKS}
    proximal_bodies = {f"{arm}_arm_{k}" for k in _PROXIMAL_LINKS}
    moving_bodies = {f"{arm}_arm_{k}" for k in _armar.ARM_JOINT_KEYS}
    out: dict[str, list[str]] = {
        "distal": [],
        "proximal": [],
        "all": [],
        "rigid": [],
        "fingers": [],
    }
    for g in spec.geoms:
        if not g.contype:
            continue
        body = _body_of(spec, g)
        # Hand bodies share the side prefix with the arm links ("right_hand", "right_arm_elb1").
        is_hand = body.startswith(hand_prefix) and not body.startswith(f"{arm}_arm_")
        if body in distal_bodies or is_hand:
            out["distal"].append(g.name)
        elif body in proximal_bodies:
            out["proximal"].append(g.name)
        if body in moving_bodies or is_hand:
            out["all"].append(g.name)
        if body == f"{arm}_arm_wri2" or is_hand:
            out["rigid"].append(g.name)
        if is_hand and body.endswith(("_proximal", "_distal")):
            out["fingers"].append(g.name)
    return out


def _add_known_box(
    spec: mujoco.MjSpec, name: str, box: BoxSpec, c: KinematicsConfig, margin: float
) -> None:
    """Floor, four walls and a table top around ``box``'s inner volume, as static geoms."""
    t = c.wall
    sx, sy, sz = box.size
    quat = [float(np.cos(box.yaw / 2)), 0.0, 0.0, float(np.sin(box.yaw / 2))]
    body = spec.worldbody.add_body(
        name=f"{_OBSTACLE_PREFIX}{name}", pos=list(box.center), quat=quat
    )
    th = c.table_thickness
    hx, hy = sx / 2 + t + c.table_overhang, sy / 2 + t + c.table_overhang
    parts = [
        *box.wall_parts(t),
        ("table", (0.0, 0.0, -sz / 2 - t - th / 2), (hx, hy, th / 2)),
    ]
    for part, pos, half in parts:
        body.add_geom(
            name=f"{_OBSTACLE_PREFIX}{name}/{part}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=list(pos),
            size=list(half),
            contype=_OBSTACLE_CONTYPE,
            conaffinity=_OBSTACLE_CONAFFINITY,
            margin=margin,
            group=1,
        )
