"""What the robot knows about its own body: ``ArmKinematics``, the one facade over ARMAR-6's
kinematics, inverse kinematics with mink, collision checks against itself and the known boxes
and tables, and joint-path planning.

The pieces live in one module each, and ``ArmKinematics`` delegates to them:

- ``_selfmodel``: building the self-model (the robot-only MjSpec, the per-arm IK models, the
  collision model with the known boxes and the mocap "ghost" hands), ``KinematicsConfig``;
- ``_ik``: ``solve_ik`` with its seeds and restarts, ``IKResult``;
- ``_collision``: ``collisions``, ``hand_collisions``, ``segment_free``, ``body_spheres``,
  ``Contact``;
- ``_paths``: ``plan_joint_path`` (RRT-connect and shortcutting).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError
from affordgrasp.execution import _collision, _ik, _paths
from affordgrasp.execution._collision import Contact
from affordgrasp.execution._ik import BRANCH_JUMP_RAD, R_FLIP_Z, IKResult, rotation_angle
from affordgrasp.execution._selfmodel import (
    ARMS,
    MAX_EXTRA_CLEARANCE,
    N_ARM_JOINTS,
    KinematicsConfig,
    RigidGeom,
    _armar,
    build_self_model,
    check_arm,
    q8,
)
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.robot import Arm

__all__ = [
    "ARMS",
    "MAX_EXTRA_CLEARANCE",
    "N_ARM_JOINTS",
    "R_FLIP_Z",
    "ArmKinematics",
    "Contact",
    "IKResult",
    "IKWalk",
    "KinematicsConfig",
    "RigidGeom",
    "rotation_angle",
]


@dataclass(frozen=True)
class IKWalk:
    """IK along a Cartesian path, pose by pose (``ArmKinematics.ik_along``).

    Attributes:
        q: (K + 1, 8) the start, then the solution of each pose reached, rad.
        failed: Index of the first pose not reached, None when all were.
        problem: Why not: "ik" (no solution), "jump" (the solution is more than
            ``BRANCH_JUMP_RAD`` from the last: another IK branch) or "collision".
        reason: The IK's reason for "ik".
        contact: The first contact for "collision".
    """

    q: NDArray[np.float64]
    failed: int | None = None
    problem: Literal["ik", "jump", "collision"] | None = None
    reason: str | None = None
    contact: Contact | None = None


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
        self.boxes: dict[str, BoxSpec] = dict(boxes or {})
        for name, box in self.boxes.items():
            if not isinstance(box, BoxSpec):
                raise InputError(f"box {name!r} must be a BoxSpec, got {type(box).__name__}")
        self._model = build_self_model(self.boxes, self.config)
        rng = np.random.default_rng(0)
        self._seeds = {arm: _ik.build_seed_library(self._model.arms[arm], arm, rng) for arm in ARMS}

    def __repr__(self) -> str:
        return f"ArmKinematics(boxes={sorted(self.boxes)}, config={self.config!r})"

    # --- queries ------------------------------------------------------------------------------

    def joint_names(self, arm: Arm) -> tuple[str, ...]:
        """The 8 joint names of ``arm`` in the simulator's unprefixed naming."""
        return _armar.LAYOUT.arm_joints(check_arm(arm))

    def joint_limits(self, arm: Arm) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(lower, upper), each (8,), rad; ±inf for the joints that turn without limit."""
        ik = self._model.arms[check_arm(arm)]
        return ik.lower.copy(), ik.upper.copy()

    def rigid_hand_geoms(self, arm: Arm) -> tuple[RigidGeom, ...]:
        """The open hand's and last wrist link's collision primitives in the TCP frame."""
        return self._model.collision.rigid[check_arm(arm)]

    def body_spheres(
        self, q: Mapping[Arm, ArrayLike], *, margin: float = 0.02
    ) -> NDArray[np.float64]:
        """(K, 4) spheres (centre, m, robot frame; radius, m) that cover both arms and hands
        at joint positions ``q`` (arm -> (8,) rad; a missing arm is at home), each collision
        primitive grown by ``margin``: the robot's self-model for the camera's self filter.

        A box or capsule is covered by spheres along its longest axis, spaced no wider than
        their cross-section, so the cover overshoots the primitive by little.
        """
        return _collision.body_spheres(self._model, q, margin=margin)

    def park(self, arm: Arm) -> NDArray[np.float64]:
        """(8,) joint positions of the park pose, rad: the arm hanging down beside the body,
        out of the other arm's way between the boxes and out of the head camera's view."""
        ik = self._model.arms[check_arm(arm)]
        return np.clip(np.zeros(N_ARM_JOINTS), ik.lower, ik.upper)

    def home(self, arm: Arm) -> NDArray[np.float64]:
        """(8,) joint positions of the home pose, rad."""
        return self._model.home[check_arm(arm)].copy()

    def box_under(self, p: ArrayLike) -> BoxSpec | None:
        """The known box whose footprint holds the point ``p`` (3,), robot frame, if any."""
        p = np.asarray(p, dtype=np.float64)
        for box in self.boxes.values():
            if box.contains(np.array([[p[0], p[1], box.center[2]]]))[0]:
                return box
        return None

    def fk(self, arm: Arm, q: ArrayLike) -> SE3:
        """TCP pose of ``arm`` at joint positions ``q`` (8,), rad, robot frame."""
        ik = self._model.arms[check_arm(arm)]
        cfg = ik.configuration
        cfg.update(q8(q))
        return SE3.from_rotation_and_translation(
            cfg.data.site_xmat[ik.site_id].reshape(3, 3), cfg.data.site_xpos[ik.site_id]
        )

    def within_limits(self, arm: Arm, q: ArrayLike, tol: float = 1e-6) -> bool:
        """Whether ``q`` (8,), rad, is within ``arm``'s joint limits, up to ``tol`` rad."""
        return _ik.within_limits(self._model.arms[check_arm(arm)], q, tol)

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
        return _ik.solve_ik(
            self._model,
            self._seeds,
            arm,
            T_robot_tcp_target,
            q_seed=q_seed,
            symmetric=symmetric,
            restarts=restarts,
            avoid_collisions=avoid_collisions,
            q_other=q_other,
        )

    def ik_along(
        self,
        arm: Arm,
        poses: Sequence[SE3],
        q_start: ArrayLike,
        *,
        seeds: Sequence[NDArray[np.float64]] | None = None,
        check: Callable[[int], bool] = lambda k: True,
        q_other: ArrayLike | None = None,
        hand_closed: bool = False,
        tolerance: float = 0.0,
    ) -> IKWalk:
        """Solve IK for ``poses`` in order from ``q_start`` (8,), rad, as a Cartesian move is
        driven: each seeded with the last solution (or ``seeds[k]``), no restarts, and no
        joint step over ``BRANCH_JUMP_RAD``; at the poses where ``check(k)`` the solution
        must also be free (:meth:`collisions` with ``q_other``, ``hand_closed``,
        ``tolerance``). Stops at the first pose that fails."""
        q = np.asarray(q_start, dtype=np.float64)
        qs = [q]
        for k, T in enumerate(poses):
            ik = self.solve_ik(arm, T, q_seed=q if seeds is None else seeds[k], restarts=0)
            if not ik.success:
                return IKWalk(np.asarray(qs), k, "ik", reason=ik.reason)
            if np.max(np.abs(ik.q - q)) > BRANCH_JUMP_RAD:
                return IKWalk(np.asarray(qs), k, "jump")
            if check(k):
                hits = self.collisions(
                    arm, ik.q, q_other=q_other, hand_closed=hand_closed, tolerance=tolerance
                )
                if hits:
                    return IKWalk(np.asarray(qs), k, "collision", contact=hits[0])
            q = ik.q
            qs.append(q)
        return IKWalk(np.asarray(qs))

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
        return _collision.collisions(
            self._model,
            arm,
            q,
            q_other=q_other,
            hand_closed=hand_closed,
            tolerance=tolerance,
            clearance=clearance,
        )

    def hand_collisions(
        self, arm: Arm, T_robot_tcp: SE3, *, clearance: float = 0.0
    ) -> tuple[Contact, ...]:
        """Contacts of ``arm``'s open hand and last wrist link, put at ``T_robot_tcp``, with the
        known boxes and tables (or nearer to them than ``clearance``, m, at most
        ``MAX_EXTRA_CLEARANCE``); needs no IK (these parts are rigid in the TCP frame).

        Any pose with contacts here collides whatever the arm's joints: a cheap first test.
        """
        return _collision.hand_collisions(self._model, arm, T_robot_tcp, clearance=clearance)

    def hand_sweep_collisions(
        self,
        arm: Arm,
        T_robot_tcp: SE3,
        *,
        top_z: float,
        step: float = 0.01,
        clearance: float = 0.0,
    ) -> tuple[float, tuple[Contact, ...]] | None:
        """(height above ``T_robot_tcp``, contacts) where ``arm``'s open hand, moved straight
        down from TCP height ``top_z`` to ``T_robot_tcp``, first meets a known box or table
        (or comes nearer than ``clearance``, m); None when the way down is clear. Endpoints
        alone miss a hand that straddles a wall.
        """
        return _collision.hand_sweep_collisions(
            self._model, arm, T_robot_tcp, top_z=top_z, step=step, clearance=clearance
        )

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
        Within ``_collision.END_ZONE`` rad of any configuration in ``ends`` no clearance is
        asked."""
        return _collision.segment_free(
            self._model,
            arm,
            q_from,
            q_to,
            q_other=q_other,
            resolution=resolution,
            hand_closed=hand_closed,
            tolerance=tolerance,
            clearance=clearance,
            ends=ends,
        )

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
        return _paths.plan_joint_path(
            self._model,
            arm,
            q_from,
            q_to,
            q_other=q_other,
            max_iterations=max_iterations,
            seed=seed,
            hand_closed=hand_closed,
            tolerance=tolerance,
            clearance=clearance,
        )
