"""The executor's motion planner: every move of a grasp as a joint trajectory, planned before
the move starts (so an unreachable path fails before it is driven).

Cartesian moves are mink IK (``ArmKinematics.solve_ik``) along straight, slerped TCP paths;
free moves are collision-free joint paths (``ArmKinematics.plan_joint_path``: straight, or
around obstacles by RRT-connect); both timed minimum-jerk within ``ExecutorConfig``'s speed
limits. The transport is a VMP (fitted once to :func:`placing_demonstration`) through a
via-point over the rims, else a joint path checked against what the hand holds
(``held_clash``). A move that cannot be planned raises ``PhaseFailure("unreachable", ...)``.

The planner keeps nothing of one execution: what it needs to know of the arm at the moment
of planning comes in an :class:`ArmState`. Joint vectors are (8,), rad; poses robot frame.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances import GraspAffordance
from affordgrasp.execution._config import ExecutorConfig
from affordgrasp.execution._feasibility import GraspPlan, plan_grasp, tcp_pose_from_labels
from affordgrasp.execution._held import HELD_MARGIN, HeldObject, held_clash
from affordgrasp.execution._kinematics import ArmKinematics, rotation_angle
from affordgrasp.execution._placing import find_place_poses, top_down_rotations
from affordgrasp.execution._report import FailureCode, PhaseFailure
from affordgrasp.execution._seen import SeenObstacles
from affordgrasp.execution._selfmodel import MAX_EXTRA_CLEARANCE
from affordgrasp.execution._trajectory import (
    MIN_JERK_PEAK,
    Trajectory,
    constant_speed_times,
    interpolate,
    inverse_min_jerk,
    min_jerk,
    min_jerk_duration,
    resample_joint_path,
    slerp,
)
from affordgrasp.execution._vmp import VMP
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.robot import Arm


def placing_demonstration(n: int = 200) -> NDArray[np.float64]:
    """(n, 3) demonstration of a placing motion, m: lift, carry 0.6 m aside, lower by 5 cm.

    The VMP keeps its shape (a smooth arc) and generalises start, goal and the via-point.
    """
    s = np.linspace(0.0, 1.0, n)
    carry = min_jerk(s)
    x = 0.1 * carry
    y = -0.6 * carry
    z = -0.05 * carry + 0.12 * np.sin(np.pi * s) ** 2
    return np.stack([x, y, z], axis=1)


# How far the idle arm's moves keep from the robot and the boxes away from their end points, m:
# the most the self-model checks (MAX_EXTRA_CLEARANCE).
IDLE_CLEARANCE = MAX_EXTRA_CLEARANCE


@dataclass(frozen=True, eq=False)
class ArmState:
    """What planning needs to know of the moving arm at one instant.

    Attributes:
        arm: The arm that moves.
        q_other: (8,) the other arm's joint positions, rad (its home when the robot has none).
        hand_closed: The hand has closed (on an object, or on nothing yet known).
        tolerance: How far planned paths may overlap the known obstacles, m
            (``ExecutorConfig.path_tolerance`` once the hand has closed or while recovering,
            else 0).
        held: How far what the hand holds reaches from the TCP.
    """

    arm: Arm
    q_other: NDArray[np.float64]
    hand_closed: bool
    tolerance: float
    held: HeldObject


class MotionPlanner:
    """Plans the executor's moves (see the module docstring).

    Args:
        kinematics: The robot's self-model with the known boxes (source and target).
        config: The executor's speeds and clearances.
        vmp: Transport primitive, fitted.
    """

    def __init__(self, kinematics: ArmKinematics, config: ExecutorConfig, vmp: VMP) -> None:
        self.kinematics = kinematics
        self.config = config
        self.vmp = vmp

    def __repr__(self) -> str:
        return f"MotionPlanner(kinematics={self.kinematics!r}, config={self.config!r})"

    # --- the grasp --------------------------------------------------------------------------

    def grasp(
        self,
        affordance: GraspAffordance,
        obstacles: SeenObstacles | None,
        arm: Arm,
        *,
        q_current: NDArray[np.float64],
        q_other: NDArray[np.float64],
        raise_on_failure: bool,
    ) -> GraspPlan:
        """Plan taking ``affordance`` with ``arm`` from ``q_current``, the other arm at
        ``q_other``: the labelled way (turn, tilt) when it still works, else planned afresh.
        With ``raise_on_failure`` an infeasible plan raises "unreachable" or "collided"."""
        c = self.config
        T_tcp = tcp_pose_from_labels(affordance, arm)
        plan = None
        if T_tcp is not None:
            # The labelled way to take the grasp (turn, tilt), re-planned from the joints now.
            plan = plan_grasp(
                self.kinematics,
                T_tcp,
                arm,
                q_current=q_current,
                q_other=q_other,
                prepose_offset=c.prepose_offset,
                tilts_deg=(0.0,),
                flips=False,
                lift_height=c.lift_height,
                level=False,
                yaws_deg=(),  # already turned as labelled
            )
            if not plan.feasible:
                plan = None
        if plan is None:
            plan = plan_grasp(
                self.kinematics,
                affordance.T_robot_grasp,
                arm,
                q_current=q_current,
                q_other=q_other,
                prepose_offset=c.prepose_offset,
                obstacles=obstacles,
                segment=affordance.segments,
                lift_height=c.lift_height,
                width=affordance.width,
            )
        if raise_on_failure and not plan.feasible:
            code: FailureCode = "unreachable" if not plan.reachable else "collided"
            raise PhaseFailure(code, f"cannot take the grasp with the {arm} arm: {plan.reason}")
        return plan

    def safe_z(self, p: NDArray[np.float64], state: ArmState) -> float:
        """Lowest TCP height at which the hand (and what it holds) moves freely over the
        point ``p`` (3,), m; -inf over no known box."""
        box = self.kinematics.box_under(p)
        if box is None:
            return -np.inf
        return box.top_z + self.config.safe_height + (state.held.hang if state.hand_closed else 0.0)

    def above_prepose(self, plan: GraspPlan, state: ArmState) -> tuple[SE3, NDArray[np.float64]]:
        """A collision-free pose above the pre-pose, and its joint positions: at the safe
        height over the box if that pose is free, else halfway down, else the pre-pose."""
        T_pre = plan.T_robot_tcp_prepose
        p_pre = T_pre.translation
        z_safe = max(p_pre[2], self.safe_z(p_pre, state))
        why: str | None = None
        for z in (z_safe, (z_safe + p_pre[2]) / 2, p_pre[2]):
            T = SE3.from_rotation_and_translation(T_pre.rotation(), [p_pre[0], p_pre[1], z])
            ik = self.kinematics.solve_ik(
                state.arm, T, q_seed=plan.q_prepose, avoid_collisions=True, q_other=state.q_other
            )
            if ik.success and not ik.contacts:
                return T, ik.q
            why = ik.reason if not ik.success else f"it collides: {ik.contacts[0]}"
        raise PhaseFailure("unreachable", f"no pose above the pre-pose: {why}")

    def approach(
        self,
        plan: GraspPlan,
        q_start: NDArray[np.float64],
        state: ArmState,
        *,
        close_height: float | None,
    ) -> Trajectory | None:
        """The guarded approach from ``q_start`` towards the grasp centre and on by
        ``approach_overshoot``, at ``approach_speed`` (None when the TCP is there already).

        It never takes the TCP lower than ``floor_clearance`` over the floor of the box, and a
        grasp lower than ``close_height`` over it ends with the TCP that high; the overshoot
        is cut where the arm would touch a known box.
        """
        c = self.config
        kin = self.kinematics
        T_start = kin.fk(state.arm, q_start)
        p_start = T_start.translation
        p_grasp = plan.T_robot_tcp_grasp.translation
        direction = p_grasp - p_start
        length = float(np.linalg.norm(direction))
        if length < 1e-6:
            return None
        direction /= length
        end = length + c.approach_overshoot
        box = kin.box_under(p_grasp)
        if box is not None and direction[2] < -1e-6:
            # Never drive the TCP into the floor of the box if the contact went unnoticed.
            floor_limit = (p_start[2] - (box.floor_z + c.floor_clearance)) / -direction[2]
            end = min(end, max(floor_limit, length))
            if close_height is not None:
                low = (p_start[2] - (box.floor_z + close_height)) / -direction[2]
                if low < length:
                    end = min(end, max(low, 0.0))
        T_end = SE3.from_rotation_and_translation(
            plan.T_robot_tcp_grasp.rotation(), p_start + end * direction
        )
        n = max(2, int(np.ceil(end / 0.005)) + 1)
        s = np.linspace(0.0, 1.0, n)
        # Seeds on the joint line through a grasp solution on the arm's present branch,
        # extrapolated past it.
        ik = kin.solve_ik(state.arm, plan.T_robot_tcp_grasp, q_seed=q_start, restarts=0)
        q_grasp = ik.q if ik.success else plan.q_grasp
        q_end_hint = q_start + (q_grasp - q_start) * (end / length)
        last_needed = int(np.searchsorted(s * end, length - 1e-9))
        # The approach is slow and guarded by the wrist sensor, which stops it on any contact:
        # a path re-solved from the arm's present pose may overlap a box a little more than
        # the labelled grasp did (``path_tolerance``); a low grasp's fingertips meet the floor.
        q_path = self.ik_path(
            interpolate(T_start, T_end, s[1:]),
            q_start,
            "approach",
            state,
            q_goal=q_end_hint,
            s=s[1:],
            truncate_after=last_needed - 1,
            tolerance=c.path_tolerance,
        )
        times = constant_speed_times(s[: len(q_path)] * end, c.approach_speed, ramp=0.15)
        return Trajectory(times, q_path)

    def lift(self, q_start: NDArray[np.float64], state: ArmState) -> Trajectory | None:
        """Straight up by ``lift_height`` (at least to the safe height over the box); where the
        arm would meet something known (the other arm) above the hand's own safe height, the
        lift ends there. None when it is blocked right away."""
        c = self.config
        p = self.kinematics.fk(state.arm, q_start).translation
        z_safe = self.safe_z(p, state)
        # The hand itself must clear the rim; the extra height for what it holds is taken as
        # far as the arm reaches (the transport's via-point goes higher still).
        return self._up(
            q_start, state, max(p[2] + c.lift_height, z_safe), z_safe - state.held.hang, "lift"
        )

    def rise(self, q_start: NDArray[np.float64], state: ArmState, z: float) -> Trajectory | None:
        """Straight up towards height ``z``, m, as far as the arm gets without meeting anything
        known: a retreat that cannot go all the way still takes the hand off what it touched
        before the arm swings back. None when not even the first centimetre is free."""
        p = self.kinematics.fk(state.arm, q_start).translation
        return self._up(q_start, state, z, p[2], "retreat")

    def _up(
        self, q_start: NDArray[np.float64], state: ArmState, z: float, z_needed: float, what: str
    ) -> Trajectory | None:
        """Straight up to ``z`` at ``lift_speed``, ending early where the arm is blocked above
        ``z_needed`` (blocked below it: ``PhaseFailure``)."""
        c = self.config
        T_now = self.kinematics.fk(state.arm, q_start)
        p = T_now.translation
        T_up = SE3.from_rotation_and_translation(T_now.rotation(), [p[0], p[1], z])
        # 1 cm steps, one of them ending at ``z_needed`` itself: what must be reached is
        # that height, not the next step past it (the labels check the lift up to it).
        s_needed = float(np.clip((z_needed - p[2]) / max(z - p[2], 1e-9), 0.0, 1.0))
        n_below = int(np.ceil(s_needed * (z - p[2]) / 0.01)) if s_needed > 0 else 0
        n_above = max(1 if n_below == 0 else 0, int(np.ceil((1.0 - s_needed) * (z - p[2]) / 0.01)))
        s = np.concatenate(
            [np.linspace(0.0, s_needed, n_below + 1), np.linspace(s_needed, 1.0, n_above + 1)[1:]]
        )
        needed = n_below
        q_path = self.ik_path(
            interpolate(T_now, T_up, s[1:]), q_start, what, state, truncate_after=needed - 1
        )
        if len(q_path) < 2:
            return None
        s = s[: len(q_path)]
        tcp = p[None] + (s * (z - p[2]))[:, None] * np.array([0.0, 0.0, 1.0])
        duration = self._duration(tcp, 0.0, q_path, c.lift_speed)
        return Trajectory(duration * inverse_min_jerk(s / s[-1]), q_path)

    # --- the transport ----------------------------------------------------------------------

    def place_poses(
        self,
        target_box: BoxSpec,
        R_now: NDArray[np.float64],
        q_now: NDArray[np.float64],
        state: ArmState,
    ) -> Iterator[tuple[SE3, NDArray[np.float64]]]:
        """Reachable, collision-free TCP poses above the target box, in order of preference
        (see find_place_poses); "unreachable" when there is none."""
        found = find_place_poses(
            self.kinematics,
            state.arm,
            target_box,
            R_robot_tcp=R_now,
            q_seed=q_now,
            q_other=state.q_other,
            hang=state.held.hang,
        )
        first = next(found, None)
        if first is None:
            raise PhaseFailure(
                "unreachable", f"no reachable pose above the target box for the {state.arm} arm"
            )
        yield first
        yield from found

    def vmp_transport(
        self, T_now: SE3, T_place: SE3, q_now: NDArray[np.float64], state: ArmState
    ) -> tuple[Trajectory | None, str]:
        """The VMP from ``T_now`` to ``T_place`` through a via-point over the rims, and why
        the last try failed (None when every one did). The via-point clears the rims by the
        held object's reach if the arm gets there, else by half of it, else by nothing."""
        reason = ""
        for share in (1.0, 0.5, 0.0):
            try:
                traj = self._vmp_path(T_now, T_place, q_now, state, hang=share * state.held.hang)
                return traj, ""
            except PhaseFailure as failure:
                reason = failure.detail
            if state.held.hang == 0.0:
                break
        return None, reason

    def _vmp_path(
        self,
        T_now: SE3,
        T_place: SE3,
        q_now: NDArray[np.float64],
        state: ArmState,
        *,
        hang: float,
    ) -> Trajectory:
        c = self.config
        p0, p1 = T_now.translation, T_place.translation
        rims = [b.top_z + c.safe_height + hang for b in self.kinematics.boxes.values()]
        z_via = max([p0[2], p1[2], *rims]) + c.via_clearance
        via = np.array([(p0[0] + p1[0]) / 2, (p0[1] + p1[1]) / 2, z_via])
        n = max(20, int(np.ceil(np.linalg.norm(p1 - p0) / 0.01)))
        x = np.linspace(1.0, 0.0, n + 1)
        positions = self.vmp.at(x, start=p0, goal=p1, via_points=[(0.5, via)])
        s = min_jerk(1.0 - x)
        rotations = slerp(T_now.rotation(), T_place.rotation(), s)
        poses = [
            SE3.from_rotation_and_translation(R, pos)
            for R, pos in zip(rotations[1:], positions[1:], strict=True)
        ]
        q_path = self.ik_path(poses, q_now, "transport", state)
        # Phase runs linearly in time (x = 1 - t / T); T keeps every speed within its limit.
        dx = 1.0 / n
        v = np.max(np.linalg.norm(np.diff(positions, axis=0), axis=1)) / dx
        w = max(
            rotation_angle(rotations[k], rotations[k + 1]) / dx for k in range(len(rotations) - 1)
        )
        qd = float(np.max(np.abs(np.diff(q_path, axis=0)))) / dx
        duration = max(v / c.max_tcp_speed, w / c.max_tcp_rotation_speed, qd / c.max_joint_speed)
        return Trajectory(max(duration, 1.0) * (1.0 - x), q_path)

    def held_joint_transport(
        self,
        q_now: NDArray[np.float64],
        T_now: SE3,
        T_place: SE3,
        q_place: NDArray[np.float64],
        target_box: BoxSpec,
        state: ArmState,
    ) -> list[Trajectory]:
        """The transport when no VMP path is reachable: a joint-space move to a pose above the
        release pose high enough for the held object to clear the target box's rim (directly,
        else through a via pose over the rims between the boxes, see ``_vias``), then straight
        down to the release pose. Every joint path is checked against the held object's reach
        (``held_clash``); none clear: "unreachable" (the hand opens where it is, over the box
        it lifted from) rather than dragging the object over a wall."""
        c = self.config
        hang = state.held.hang
        p_place = T_place.translation
        z_clear = target_box.top_z + hang + 2 * HELD_MARGIN
        why = "no pose above the target box"
        for z in dict.fromkeys(
            (max(z_clear + c.via_clearance, p_place[2]), max(z_clear, p_place[2]))
        ):
            T_high = SE3.from_rotation_and_translation(
                T_place.rotation(), [p_place[0], p_place[1], z]
            )
            try:
                q_high = (
                    q_place
                    if z <= p_place[2] + 1e-6
                    else self.goal_ik(T_high, q_place, "transport", state)
                )
            except PhaseFailure as failure:
                why = failure.detail
                continue
            for via in itertools.chain([None], self._vias(T_now, T_high, state)):
                try:
                    stops = [q_now, q_high]
                    if via is not None:
                        stops.insert(1, self.goal_ik(via, (q_now + q_high) / 2, "transport", state))
                    traj = self.joint_move_through(stops, "transport", state)
                except PhaseFailure as failure:
                    why = failure.detail
                    continue
                clash = (
                    held_clash(self.kinematics, state.arm, traj.q, state.held)
                    if state.hand_closed
                    else None
                )
                if clash is not None:
                    why = clash
                    continue
                if q_high is q_place:
                    return [traj]
                try:
                    down = self.cartesian(
                        T_high,
                        T_place,
                        traj.q[-1],
                        state,
                        v_max=c.max_tcp_speed / 2,
                        what="lowering into the target box",
                        q_goal=q_place,
                    )
                except PhaseFailure as failure:
                    why = failure.detail
                    continue
                return [traj, down]
        raise PhaseFailure("unreachable", f"transport: {why}")

    def _vias(self, T_now: SE3, T_high: SE3, state: ArmState) -> Iterator[SE3]:
        """Via poses for the joint transport, in order of preference: over the rims between
        where the hand is and where it goes (the middle, then nearer either end), with the
        release orientation, then top-down at the nearest headings of a 30° grid (where one arm
        cannot reach with its hand turned one way, it often can another way), then the held
        orientation (a grasp turned or rolled carries the object tilted, and keeping it so
        sweeps it wider); ``via_clearance`` above the rims by the held object's hang, then
        without it."""
        c = self.config
        rims = max(b.top_z for b in self.kinematics.boxes.values())
        p0, p1 = T_now.translation, T_high.translation
        mid = (p0 + p1) / 2
        spots = [mid, (mid + p0) / 2, (mid + p1) / 2]
        low = rims + state.held.hang + 2 * HELD_MARGIN
        heights = [low + c.via_clearance, low]
        rotations = [T_high.rotation()]
        for R in top_down_rotations(T_high.rotation())[:4]:
            if not np.allclose(R, rotations[0], atol=1e-6):
                rotations.append(R)
        rotations.append(T_now.rotation())
        for z in heights:
            for spot in spots:
                for R in rotations:
                    yield SE3.from_rotation_and_translation(R, [spot[0], spot[1], z])

    # --- building blocks --------------------------------------------------------------------

    def ik_path(
        self,
        poses: Sequence[SE3],
        q_start: NDArray[np.float64],
        what: str,
        state: ArmState,
        *,
        q_goal: NDArray[np.float64] | None = None,
        s: NDArray[np.float64] | None = None,
        truncate_after: int | None = None,
        tolerance: float | None = None,
    ) -> NDArray[np.float64]:
        """(N + 1, 8) joint positions: ``q_start``, then one IK solution per pose.

        With ``q_goal`` (a solution at path parameter 1) each pose's IK is seeded on the joint
        line from ``q_start`` to ``q_goal`` at its path parameter ``s``, which keeps the arm's
        redundancy (elbow) on the planned branch; else seeded with the previous solution.
        Past pose index ``truncate_after`` a failing or colliding pose ends the path instead of
        failing it. ``tolerance``: overlaps with the known boxes allowed (default
        ``state.tolerance``).
        """
        seeds = None
        if q_goal is not None and s is not None:
            seeds = [q_start + s_k * (q_goal - q_start) for s_k in s[: len(poses)]]

        def optional(k: int) -> bool:
            return truncate_after is not None and k > truncate_after

        walk = self.kinematics.ik_along(
            state.arm,
            poses,
            q_start,
            seeds=seeds,
            check=lambda k: optional(k) or k % 3 == 2 or k == len(poses) - 1,
            q_other=state.q_other,
            hand_closed=state.hand_closed,
            tolerance=state.tolerance if tolerance is None else tolerance,
        )
        if walk.failed is not None and not optional(walk.failed):
            T = poses[walk.failed]
            problem = {
                "ik": f"{what}: IK fails at {T}: {walk.reason}",
                "jump": f"{what}: the arm would jump between IK branches at {T}",
                "collision": f"{what}: the path collides: {walk.contact}",
            }[str(walk.problem)]
            raise PhaseFailure("unreachable", problem)
        return walk.q

    def goal_ik(
        self, T: SE3, q_seed: NDArray[np.float64], what: str, state: ArmState
    ) -> NDArray[np.float64]:
        """A collision-free IK solution for ``T``, nearest ``q_seed``."""
        ik = self.kinematics.solve_ik(
            state.arm, T, q_seed=q_seed, avoid_collisions=True, q_other=state.q_other
        )
        if not ik.success:
            raise PhaseFailure("unreachable", f"{what}: {ik.reason}")
        if ik.contacts:
            raise PhaseFailure("unreachable", f"{what}: every solution collides: {ik.contacts[0]}")
        return ik.q

    def cartesian(
        self,
        T_from: SE3,
        T_to: SE3,
        q_start: NDArray[np.float64],
        state: ArmState,
        *,
        v_max: float,
        what: str,
        q_goal: NDArray[np.float64] | None = None,
        step: float = 0.01,
    ) -> Trajectory:
        """A straight-line, slerped TCP move as a minimum-jerk joint trajectory at a peak TCP
        speed of ``v_max``, m/s; ``q_goal`` (default: solved here) is the joint solution it
        should end in."""
        p0, p1 = T_from.translation, T_to.translation
        angle = rotation_angle(T_from.rotation(), T_to.rotation())
        n = max(2, int(np.ceil(max(float(np.linalg.norm(p1 - p0)) / step, angle / 0.05))) + 1)
        s = np.linspace(0.0, 1.0, n)
        poses = interpolate(T_from, T_to, s[1:])
        if q_goal is None:
            q_goal = self.goal_ik(T_to, q_start, what, state)
        q_path = self.ik_path(poses, q_start, what, state, q_goal=q_goal, s=s[1:])
        tcp = np.array([p0 + si * (p1 - p0) for si in s])
        duration = self._duration(tcp, angle, q_path, v_max)
        return Trajectory(duration * inverse_min_jerk(s), q_path)

    def joint_move(
        self, q_from: NDArray[np.float64], q_to: NDArray[np.float64], what: str, state: ArmState
    ) -> Trajectory:
        """A collision-free joint-space move (straight, or around obstacles by RRT-connect),
        minimum-jerk along the path, TCP and joint speeds capped."""
        return self.joint_move_through([q_from, q_to], what, state)

    def joint_move_through(
        self, stops: Sequence[NDArray[np.float64]], what: str, state: ArmState
    ) -> Trajectory:
        """One minimum-jerk joint trajectory through collision-free joint paths (straight, or
        around obstacles by RRT-connect) between consecutive ``stops``, TCP and joint speeds
        capped."""
        kin = self.kinematics
        legs: list[NDArray[np.float64]] = []
        for q_from, q_to in itertools.pairwise(stops):
            waypoints = kin.plan_joint_path(
                state.arm,
                q_from,
                q_to,
                q_other=state.q_other,
                hand_closed=state.hand_closed,
                tolerance=state.tolerance,
                clearance=self.config.motion_clearance,
            )
            if waypoints is None:
                raise PhaseFailure("unreachable", f"{what}: no collision-free joint path")
            legs.append(waypoints if not legs else waypoints[1:])
        q, s, _ = resample_joint_path(np.concatenate(legs))
        tcp = np.array([kin.fk(state.arm, qk).translation for qk in q])
        R0 = kin.fk(state.arm, q[0]).rotation()
        R1 = kin.fk(state.arm, q[-1]).rotation()
        duration = self._duration(tcp, rotation_angle(R0, R1), q, self.config.max_tcp_speed)
        return Trajectory(duration * inverse_min_jerk(s), q)

    def idle_arm_move(
        self,
        arm: Arm,
        q_from: NDArray[np.float64],
        q_to: NDArray[np.float64],
        *,
        q_other: NDArray[np.float64],
        what: str,
    ) -> Trajectory:
        """A collision-free joint-space move of the idle ``arm`` (nothing in its hand, the
        working arm still at ``q_other``), at ``idle_joint_speed`` (at least 0.5 s), keeping
        ``IDLE_CLEARANCE`` from everything away from its end points: the idle arm has no guard
        of its own, and its way between home and the park pose passes the target box."""
        waypoints = self.kinematics.plan_joint_path(
            arm, q_from, q_to, q_other=q_other, clearance=IDLE_CLEARANCE
        )
        if waypoints is None:
            raise PhaseFailure("unreachable", f"{what}: no collision-free joint path")
        q, s, length = resample_joint_path(waypoints)
        duration = max(0.5, MIN_JERK_PEAK * length / self.config.idle_joint_speed)
        return Trajectory(duration * inverse_min_jerk(s), q)

    def _duration(
        self,
        tcp_positions: NDArray[np.float64],
        rotation: float,
        q_path: NDArray[np.float64],
        v_max: float,
    ) -> float:
        c = self.config
        return min_jerk_duration(
            tcp_positions,
            rotation,
            q_path,
            max_tcp_speed=v_max,
            max_rotation_speed=c.max_tcp_rotation_speed,
            max_joint_speed=c.max_joint_speed,
        )
