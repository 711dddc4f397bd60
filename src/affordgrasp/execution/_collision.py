"""Collision queries on the self-model: an arm against the robot's body, the other arm and the
known boxes and tables; the open hand alone at a TCP pose (no IK needed); straight joint-space
segments; and the spheres that cover both arms for the camera's self filter.

Every query writes into the one ``CollisionModel.data``: not thread-safe, as MuJoCo data is not.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError
from affordgrasp.execution._selfmodel import (
    ARMS,
    GHOST_PREFIX,
    MAX_EXTRA_CLEARANCE,
    SelfModel,
    check_arm,
    q8,
)
from affordgrasp.geometry import SE3
from affordgrasp.robot import Arm

END_ZONE = 0.15  # rad: a path's clearance is not asked this close to its end points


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


def collisions(
    model: SelfModel,
    arm: Arm,
    q: ArrayLike,
    *,
    q_other: ArrayLike | None = None,
    hand_closed: bool = False,
    tolerance: float = 0.0,
    clearance: float = 0.0,
) -> tuple[Contact, ...]:
    """Contacts of ``arm`` at ``q`` (8,), rad; see ``ArmKinematics.collisions``."""
    arm = check_arm(arm)
    other: Arm = "left" if arm == "right" else "right"
    cm = model.collision
    m, d = cm.model, cm.data
    d.qpos[cm.qadr[arm]] = q8(q)
    d.qpos[cm.qadr[other]] = model.home[other] if q_other is None else q8(q_other)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    mine = cm.arm_geom_open[arm] if hand_closed else cm.arm_geom[arm]
    return _contacts(model, mine, tolerance, clearance)


def hand_collisions(
    model: SelfModel, arm: Arm, T_robot_tcp: SE3, *, clearance: float = 0.0
) -> tuple[Contact, ...]:
    """Contacts of ``arm``'s ghost hand at ``T_robot_tcp`` with the known boxes and tables,
    or nearer than ``clearance``, m; see ``ArmKinematics.hand_collisions``."""
    arm = check_arm(arm)
    cm = model.collision
    m, d = cm.model, cm.data
    mocap = cm.ghost_mocap[arm]
    d.mocap_pos[mocap] = T_robot_tcp.translation
    d.mocap_quat[mocap] = T_robot_tcp.wxyz
    try:
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        return _contacts(model, cm.ghost[arm], clearance=clearance)
    finally:
        cm.park_ghosts()


def hand_sweep_collisions(
    model: SelfModel,
    arm: Arm,
    T_robot_tcp: SE3,
    *,
    top_z: float,
    step: float = 0.01,
    clearance: float = 0.0,
) -> tuple[float, tuple[Contact, ...]] | None:
    """The first hit of the open hand moved down from TCP height ``top_z``, m, to
    ``T_robot_tcp``, every ``step`` m (or its first pass nearer than ``clearance``); see
    ``ArmKinematics.hand_sweep_collisions``."""
    for h, T in swept_poses(T_robot_tcp, top_z=top_z, step=step):
        hits = hand_collisions(model, arm, T, clearance=clearance)
        if hits:
            return h, hits
    return None


def swept_poses(
    T_robot_tcp: SE3, *, top_z: float, step: float = 0.01
) -> Iterator[tuple[float, SE3]]:
    """(height above ``T_robot_tcp``, pose) of the hand moved straight down from TCP height
    ``top_z``, m, to ``T_robot_tcp``, every ``step`` m from the bottom up, the top included."""
    R = T_robot_tcp.rotation()
    p = T_robot_tcp.translation
    span = max(float(top_z - p[2]), 0.0)
    for h in np.append(np.arange(0.0, span, step), span):
        yield float(h), SE3.from_rotation_and_translation(R, p + np.array([0.0, 0.0, h]))


def _contacts(
    model: SelfModel, mine: NDArray[np.bool_], tolerance: float = 0.0, clearance: float = 0.0
) -> tuple[Contact, ...]:
    """The contacts in the collision data that involve a geom of ``mine`` (ngeom,) and count."""
    if not 0.0 <= clearance <= MAX_EXTRA_CLEARANCE:
        raise InputError(f"clearance must be 0-{MAX_EXTRA_CLEARANCE} m, got {clearance}")
    config, cm = model.config, model.collision
    m, d = cm.model, cm.data
    out = []
    for k in range(d.ncon):
        con = d.contact[k]
        g1, g2 = int(con.geom1), int(con.geom2)
        if not (mine[g1] or mine[g2]):
            continue
        dist = float(con.dist)
        slack = tolerance if (cm.known[g1] or cm.known[g2]) else 0.0
        floor = cm.floor[g1] or cm.floor[g2]
        if floor and dist > -config.floor_allowance - slack:
            continue  # the floor's own allowance, and the tolerance on top of it
        if dist >= config.clearance + clearance - slack:
            continue
        if not mine[g1]:
            g1, g2 = g2, g1
        name1 = m.geom(g1).name
        if name1.startswith(GHOST_PREFIX):
            name1 = name1.split("/", 2)[2]
        out.append(Contact(name1, m.geom(g2).name, dist))
    return tuple(out)


def segment_free(
    model: SelfModel,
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
    ``resolution`` rad; see ``ArmKinematics.segment_free``."""
    a, b = q8(q_from), q8(q_to)
    n = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
    for k in range(1, n + 1):
        q = a + (k / n) * (b - a)
        near_end = any(np.max(np.abs(q - e)) < END_ZONE for e in ends)
        if collisions(
            model,
            arm,
            q,
            q_other=q_other,
            hand_closed=hand_closed,
            tolerance=tolerance,
            clearance=0.0 if near_end else clearance,
        ):
            return False
    return True


def body_spheres(
    model: SelfModel, q: Mapping[Arm, ArrayLike], *, margin: float = 0.02
) -> NDArray[np.float64]:
    """(K, 4) spheres (centre, m, robot frame; radius, m) over both arms and hands at ``q``
    (arm -> (8,) rad), each primitive grown by ``margin``, m; see ``ArmKinematics.body_spheres``.

    A box or capsule is covered by spheres along its longest axis, spaced no wider than
    their cross-section, so the cover overshoots the primitive by little.
    """
    if not (np.isfinite(margin) and margin >= 0):
        raise InputError(f"margin must be >= 0 m, got {margin}")
    cm = model.collision
    m, d = cm.model, cm.data
    for arm in ARMS:
        d.qpos[cm.qadr[arm]] = q8(q[arm]) if arm in q else model.home[arm]
    mujoco.mj_kinematics(m, d)
    out: list[NDArray[np.float64]] = []
    for g in np.flatnonzero(cm.arm_geom["right"] | cm.arm_geom["left"]):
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
