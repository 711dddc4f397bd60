from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3, BoxSpec, matrix_from_quaternion, quaternion_from_matrix
from affordgrasp.sim.camera import T_robot_camera
from affordgrasp.sim.cell._build import ROBOT_PREFIX, build_cell_spec, camera_name, park_position
from affordgrasp.sim.cell._config import CellConfig
from affordgrasp.sim.objects import ObjectSpec, body_name
from affordgrasp.sim.objects._spec import primitive_points

# An object counts as in a box while its centre of mass is over the inner floor, no lower than
# this below the floor and no higher than IN_BOX_ABOVE above the rim (a pile may overtop it).
IN_BOX_BELOW = 0.02
IN_BOX_ABOVE = 0.15


_SHAPE_NAMES = {
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
}


@dataclass(frozen=True)
class ObjectState:
    """Simulator ground truth of one object, robot frame.

    Used only to judge outcomes (was it lifted, is it in the target box) and to write the
    ``objects`` list of scene.json. The perception and grasping pipeline never reads it.

    Attributes:
        name: Object name.
        source: Generator kind or the file it was loaded from.
        position: Origin of the object frame, (3,), m.
        quaternion: Orientation of the object frame, ``wxyz``.
        com: Centre of mass, (3,), m.
        aabb_min: Lower corner of the axis-aligned bounding box, (3,), m.
        aabb_max: Upper corner, (3,), m.
        in_box: Centre of mass inside the source box (see ``IN_BOX_BELOW``/``IN_BOX_ABOVE``).
        in_target: The same for the target box.
        speed: Linear speed, m/s.
    """

    name: str
    source: str
    position: NDArray[np.float64]
    quaternion: NDArray[np.float64]
    com: NDArray[np.float64]
    aabb_min: NDArray[np.float64]
    aabb_max: NDArray[np.float64]
    in_box: bool
    in_target: bool
    speed: float

    def to_dict(self) -> dict[str, object]:
        return {
            "name": self.name,
            "source": self.source,
            "in_box": self.in_box,
            "in_target": self.in_target,
            "position": self.position.tolist(),
            "quaternion_wxyz": self.quaternion.tolist(),
            "com": self.com.tolist(),
            "aabb_min": self.aabb_min.tolist(),
            "aabb_max": self.aabb_max.tolist(),
        }


@dataclass(frozen=True)
class SettleResult:
    """How one settle ended: simulated time taken, s, whether it came to rest, the final speeds."""

    time: float
    settled: bool
    max_speed: float
    max_angular_speed: float


@dataclass(frozen=True)
class DropRecord:
    """One object's way into the box: how often it was dropped and where it ended."""

    name: str
    drops: int
    in_box: bool
    settle_time: float


def in_box(box: BoxSpec, points_robot: NDArray[np.float64]) -> NDArray[np.bool_]:
    """(N,) mask: points (N, 3), m, over the box's inner floor, between just below the floor and
    ``IN_BOX_ABOVE`` over the rim."""
    p = box.to_box_frame(points_robot)
    half = np.asarray(box.size) / 2
    inside: NDArray[np.bool_] = (
        (np.abs(p[:, 0]) <= half[0])
        & (np.abs(p[:, 1]) <= half[1])
        & (p[:, 2] >= -half[2] - IN_BOX_BELOW)
        & (p[:, 2] <= half[2] + IN_BOX_ABOVE)
    )
    return inside


class Cell:
    """The work cell in MuJoCo: tables, a source and a target box, the head camera, the objects.

    Objects start parked (weightless, out of the way); :meth:`drop_objects` drops them into the
    source box one by one as a person would, and lets each come to rest. Placing an object at
    its release pose (and picking up one that fell out) is the person filling the box; from then
    on objects move only by physics, held by contact and friction, never welded or moved.
    The MuJoCo world frame is the robot frame where the robot starts, its odometry frame
    (robot base at the origin, z up, +x forward); a mobile platform (``CellConfig.mobile_base``)
    drives away from there on its joints.

    Args:
        objects: What goes into the box; names must be unique.
        config: Layout and physics.
    """

    def __init__(self, objects: Sequence[ObjectSpec] = (), *, config: CellConfig | None = None):
        self.config = config if config is not None else CellConfig()
        self.objects: tuple[ObjectSpec, ...] = tuple(objects)
        self.spec = build_cell_spec(self.config, self.objects)
        try:
            self.model = self.spec.compile()
        except ValueError as e:
            raise InputError(f"the cell does not compile in MuJoCo: {e}") from None
        self.data = mujoco.MjData(self.model)
        self.camera = camera_name(self.config)
        self._camera_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera)
        if self._camera_id < 0:
            raise InputError(f"the cell has no camera named {self.camera!r}")
        self._body_ids = np.array(
            [
                mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body_name(o))
                for o in objects
            ],
            dtype=np.int64,
        )
        self._qpos_adr = self.model.jnt_qposadr[self.model.body_jntadr[self._body_ids]]
        self._qvel_adr = self.model.jnt_dofadr[self.model.body_jntadr[self._body_ids]]
        self._released = np.zeros(len(self.objects), dtype=bool)
        self._geoms_of = [np.flatnonzero(self.model.geom_bodyid == b) for b in self._body_ids]
        if self.config.robot:
            _set_robot_home(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)

    # --- stepping -----------------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return float(self.data.time)

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` steps of ``config.timestep``."""
        if n < 0:
            raise InputError(f"cannot step a negative number of times ({n})")
        if n:
            mujoco.mj_step(self.model, self.data, n)

    def settle(
        self, *, max_time: float | None = None, min_time: float | None = None
    ) -> SettleResult:
        """Step until every released object is still (see :class:`SettleConfig`) or time runs out.

        Checks happen every ``check_every`` steps, so the result depends on the state only.
        """
        cfg = self.config.settle
        max_time = cfg.max_time_final if max_time is None else max_time
        min_time = cfg.min_time if min_time is None else min_time
        max_steps = int(np.ceil(max_time / self.model.opt.timestep))
        min_steps = int(np.ceil(min_time / self.model.opt.timestep))
        steps = still = 0
        lin = ang = 0.0
        while steps < max_steps:
            n = min(cfg.check_every, max_steps - steps)
            self.step(n)
            steps += n
            lin, ang = self._max_speeds()
            still = still + 1 if (lin < cfg.lin_tol and ang < cfg.ang_tol) else 0
            if steps >= min_steps and still >= cfg.still_checks:
                return SettleResult(steps * self.model.opt.timestep, True, lin, ang)
        return SettleResult(steps * self.model.opt.timestep, False, lin, ang)

    def _max_speeds(self) -> tuple[float, float]:
        if not self._released.any():
            return 0.0, 0.0
        adr = self._qvel_adr[self._released]
        qvel = self.data.qvel[adr[:, None] + np.arange(6)]
        return (
            float(np.linalg.norm(qvel[:, :3], axis=1).max()),
            float(np.linalg.norm(qvel[:, 3:], axis=1).max()),
        )

    # --- making the clutter -------------------------------------------------------------------

    def drop_objects(self, rng: np.random.Generator) -> tuple[DropRecord, ...]:
        """Drop every parked object into the source box, one by one, from just above the pile.

        Each object gets a random orientation and a random spot over the inner floor where it
        fits, is released at rest, and the pile settles before the next one. An object that ends
        outside the box is picked up and dropped again, at most ``max_redrops`` times. A last
        settle follows. Everything depends on ``rng`` and the physics, nothing on wall-clock time.
        """
        cfg = self.config.settle
        records = []
        for i in range(len(self.objects)):
            if self._released[i]:
                continue
            total = 0.0
            drops = 0
            inside = False
            for _ in range(1 + cfg.max_redrops):
                self._release(i, rng)
                drops += 1
                total += self.settle(max_time=cfg.max_time_per_drop).time
                inside = bool(in_box(self.config.source_box, self._com(i)[None])[0])
                if inside:
                    break
            records.append(DropRecord(self.objects[i].name, drops, inside, total))
        self.settle(max_time=cfg.max_time_final)
        return tuple(records)

    def _release(self, i: int, rng: np.random.Generator) -> None:
        """Hold object ``i`` still over the box in a random pose, then let go."""
        box = self.config.source_box
        obj = self.objects[i]
        pts = obj.extreme_points()
        half = np.asarray(box.size[:2]) / 2 - 0.005
        R_box_obj = np.eye(3)
        lo = hi = np.zeros(2)
        for _ in range(50):
            q = rng.normal(size=4)
            R_box_obj = matrix_from_quaternion(q)
            rot = pts @ R_box_obj.T
            lo, hi = rot[:, :2].min(axis=0), rot[:, :2].max(axis=0)
            if np.all(hi - lo <= 2 * half):
                break
        xy_lo = np.minimum(-half - lo, 0.0)
        xy_hi = np.maximum(half - hi, 0.0)
        xy = rng.uniform(np.minimum(xy_lo, xy_hi), np.maximum(xy_lo, xy_hi))
        rot_z = (pts @ R_box_obj.T)[:, 2]
        R_robot_box = box.R_robot_box()
        pos = np.asarray(box.center) + R_robot_box @ np.array([xy[0], xy[1], 0.0])
        # Let go just above whatever lies under the object's footprint, as a hand would.
        below = self._pile_top_under(box, xy + lo, xy + hi)
        pos[2] = below + self.config.settle.clearance - rot_z.min()
        R_robot_obj = R_robot_box @ R_box_obj
        adr = self._qpos_adr[i]
        self.data.qpos[adr : adr + 3] = pos
        self.data.qpos[adr + 3 : adr + 7] = quaternion_from_matrix(R_robot_obj)
        self.data.qvel[self._qvel_adr[i] : self._qvel_adr[i] + 6] = 0.0
        self.model.body_gravcomp[self._body_ids[i]] = 0.0
        self._released[i] = True
        mujoco.mj_forward(self.model, self.data)

    def _pile_top_under(
        self, box: BoxSpec, lo_box: NDArray[np.float64], hi_box: NDArray[np.float64]
    ) -> float:
        """Highest point, m, of released objects over the box-frame rectangle [lo, hi] (xy),
        or the box floor."""
        top = box.floor_z
        for i in np.flatnonzero(self._released):
            a_lo, a_hi = self._aabb(i)
            corners = box.to_box_frame(
                np.array(
                    [
                        [a_lo[0], a_lo[1], 0],
                        [a_hi[0], a_hi[1], 0],
                        [a_lo[0], a_hi[1], 0],
                        [a_hi[0], a_lo[1], 0],
                    ]
                )
            )
            c_lo, c_hi = corners[:, :2].min(axis=0), corners[:, :2].max(axis=0)
            if np.all(c_lo <= hi_box) and np.all(lo_box <= c_hi):
                top = max(top, float(a_hi[2]))
        return top

    # --- ground truth (for judging and scene.json only) ----------------------------------------

    def _com(self, i: int) -> NDArray[np.float64]:
        return np.array(self.data.xipos[self._body_ids[i]])

    def _aabb(self, i: int | np.integer) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        pts = [self._geom_points(g) for g in self._geoms_of[i]]
        allp = np.vstack(pts)
        return allp.min(axis=0), allp.max(axis=0)

    def _geom_points(self, g: int | np.integer) -> NDArray[np.float64]:
        m, d = self.model, self.data
        R = d.geom_xmat[g].reshape(3, 3)
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            mid = m.geom_dataid[g]
            adr, n = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
            local = np.asarray(m.mesh_vert[adr : adr + n], dtype=np.float64)
        else:
            shape = _SHAPE_NAMES.get(int(m.geom_type[g]), "sphere")
            local = primitive_points(shape, m.geom_size[g])
        out: NDArray[np.float64] = local @ R.T + d.geom_xpos[g]
        return out

    def object_states(self) -> tuple[ObjectState, ...]:
        """Simulator ground truth of every object, robot frame.

        Only for judging outcomes and for scene.json's ``objects``; never an input to perception,
        affordance extraction, selection or execution.
        """
        out = []
        for i, obj in enumerate(self.objects):
            b = self._body_ids[i]
            com = self._com(i)
            lo, hi = self._aabb(i)
            v = self.data.qvel[self._qvel_adr[i] : self._qvel_adr[i] + 3]
            out.append(
                ObjectState(
                    name=obj.name,
                    source=obj.source,
                    position=np.array(self.data.xpos[b]),
                    quaternion=np.array(self.data.xquat[b]),
                    com=com,
                    aabb_min=lo,
                    aabb_max=hi,
                    in_box=bool(self._released[i] and in_box(self.config.source_box, com[None])[0]),
                    in_target=bool(
                        self._released[i] and in_box(self.config.target_box, com[None])[0]
                    ),
                    speed=float(np.linalg.norm(v)),
                )
            )
        return tuple(out)

    def object_points(self, i: int) -> NDArray[np.float64]:
        """(N, 3) points on object ``i``'s collision geometry now (mesh vertices, primitives'
        sample points), robot frame: ground truth, for referees and scripted operators only."""
        return np.vstack([self._geom_points(g) for g in self._geoms_of[i]])

    def object_of_geom(self) -> NDArray[np.int64]:
        """(ngeom,) the object index of each geom, -1 for geoms of no object: ground truth, to
        read a segmentation render (scripted operators only)."""
        out = np.full(self.model.ngeom, -1, dtype=np.int64)
        for i, geoms in enumerate(self._geoms_of):
            out[geoms] = i
        return out

    def object_index(self, name: str) -> int:
        """Index of the object called ``name`` in :attr:`objects`."""
        for i, o in enumerate(self.objects):
            if o.name == name:
                return i
        raise InputError(f"no object named {name!r}; objects: {[o.name for o in self.objects]}")

    # --- camera, contacts, health -------------------------------------------------------------

    def T_robot_camera(self) -> SE3:
        """Head camera's OpenCV frame (x right, y down, z forward) to the world (odometry)
        frame: the simulator's camera pose, ground truth (for scene.json and referees)."""
        return T_robot_camera(self.model, self.data, self.camera)

    def object_contacts(self) -> list[tuple[str, str, float]]:
        """Contacts that involve an object: (geom 1, geom 2, distance in m; < 0 = overlap)."""
        m, d = self.model, self.data
        obj_bodies = set(self._body_ids.tolist())
        out = []
        for c in d.contact[: d.ncon]:
            b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
            if b1 in obj_bodies or b2 in obj_bodies:
                n1 = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, c.geom1) or str(c.geom1)
                n2 = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, c.geom2) or str(c.geom2)
                out.append((n1, n2, float(c.dist)))
        return out

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name (``mjWARN_...``), only those that occurred."""
        out = {}
        for name, w in mujoco.mjtWarning.__members__.items():
            if w == mujoco.mjtWarning.mjNWARNING:
                continue
            n = int(self.data.warning[int(w)].number)
            if n:
                out[name] = n
        return out

    @property
    def source_box(self) -> BoxSpec:
        return self.config.source_box

    @property
    def target_box(self) -> BoxSpec:
        return self.config.target_box

    def __repr__(self) -> str:
        return (
            f"Cell(objects={[o.name for o in self.objects]}, robot={self.config.robot}, "
            f"t={self.time:.3f} s)"
        )


def _set_robot_home(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """ARMAR-6 in its home pose, servos holding it (``affordgrasp.sim.robot.set_home``)."""
    from affordgrasp.sim.robot import ArmarLayout, set_home

    set_home(model, data, layout=ArmarLayout(prefix=ROBOT_PREFIX))


def build_scene(
    objects: Sequence[ObjectSpec],
    *,
    seed: int | np.random.Generator,
    config: CellConfig | None = None,
) -> tuple[Cell, tuple[DropRecord, ...]]:
    """A cell with ``objects`` dropped into the source box and settled; same seed, same pile.

    Settling runs with every body awake (so piles do not depend on sleeping); afterwards
    resting bodies may sleep when ``config.sleep`` (the default).
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    cell = Cell(objects, config=config)
    records = cell.drop_objects(rng)
    if cell.config.sleep:
        cell.model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    return cell, records


__all__ = [
    "Cell",
    "DropRecord",
    "ObjectState",
    "SettleResult",
    "build_scene",
    "in_box",
    "park_position",
]
