"""Step VI: executing one grasp and placing the object, abortable at every control tick.

``GraspExecutor.execute`` runs the paper's sequence (section IV-D) as a state machine:

    PRE_POSE -> APPROACH -> CLOSE -> LIFT -> TRANSPORT -> RELEASE -> RETURN

- PRE_POSE: the grasp is planned (``plan_grasp``); if the idle arm is in the way it is parked
  first. Then a collision-free joint-space move (RRT-connect when the straight one is not;
  TCP speed capped) to a pose above the grasp at a safe height, and straight down to the
  pre-pose (the grasp lifted by ``prepose_offset`` along z).
- APPROACH: guarded move at low speed towards the grasp centre; it stops when the wrist
  force changes by ``contact_force`` from its reading at the start of the move, or at the
  grasp centre plus ``approach_overshoot`` (then the hand closes anyway). A grasp lower than
  ``close_height`` over a box's floor stops with the TCP that high: the closing fingers reach
  about 5 cm below the TCP and then sweep along the floor under the object's sides.
- CLOSE: the hand closure is ramped (the predefined grasp trajectory) until the fingers stop.
- LIFT: straight up; a hand that closed on nothing is empty, and the grasp "missed".
- TRANSPORT: a VMP (fitted once to a lift-carry-lower demonstration) from the lift to above
  the target box, through a via-point above the rims; orientation slerped. A hand that
  becomes empty on the way "dropped" the object. When the camera did not see the object
  after the lift and no transport clears its whole reach, it is planned again for the object
  as it lay in the box, rigid in the hand (``held_as_it_lay``).
- RELEASE: the hand opens over the target box.
- RETURN: back to the joint positions the arm had when ``execute`` was called (and the idle
  arm to its own, if it was parked).

An abort (the ``abort`` callable, polled every tick) or a failure in any phase opens the hand,
lifts it straight out of the box it is in (where the way up is blocked, as far as it is free)
and returns the arm to its initial pose.

Everything the executor decides from is what a real robot has: joint positions, its own
kinematics (``ArmKinematics``), the wrist F/T sensor, the hand closure and the known boxes.
Motions are joint position targets streamed every ``control_dt``, computed by mink IK along
Cartesian paths before each move starts (so an unreachable path fails before it is driven).

This module is the state machine. One execution in progress and its control loop are a
``Run`` (``_run``); the moves are planned by the ``MotionPlanner`` (``_motion``, timed by
``_trajectory``); what the hand holds is measured and checked in ``_held``; a pull's press and
drag are in ``_pulling``; the phases, the configuration and the report in ``_config`` and
``_report``.
"""

from __future__ import annotations

import contextlib
import itertools
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances import GraspAffordance
from affordgrasp.execution._config import ExecutorConfig, Phase
from affordgrasp.execution._feasibility import GraspPlan
from affordgrasp.execution._held import HeldObject, held_as_it_lay, held_reach, measure_held
from affordgrasp.execution._kinematics import ArmKinematics
from affordgrasp.execution._motion import ArmState, MotionPlanner, placing_demonstration
from affordgrasp.execution._placing import can_place
from affordgrasp.execution._pull_plan import PullPlan
from affordgrasp.execution._pulling import press_and_drag
from affordgrasp.execution._report import ExecutionError, ExecutionReport, PhaseFailure
from affordgrasp.execution._run import Run
from affordgrasp.execution._seen import SeenObstacles
from affordgrasp.execution._trajectory import Trajectory, straight_joint_move
from affordgrasp.execution._vmp import VMP
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.robot import Arm, Robot

# Release poses the transport tries, in ``place_poses``' order, before it gives up.
PLACE_POSES = 4
# Share of the lift's duration after which it is guarded against collisions (the reading then
# is the reference: the object's weight is taken by then).
_LIFT_GUARD_DELAY = 0.4


class GraspExecutor:
    """Runs grasp executions on a robot (see the module docstring).

    Args:
        robot: Any :class:`~affordgrasp.robot.Robot` (``SimRobot`` in the simulated cell).
        kinematics: The robot's self-model with the known boxes (source and target).
        config: Speeds, thresholds and timeouts.
        vmp: Transport primitive; default one fitted to :func:`placing_demonstration`.
    """

    def __init__(
        self,
        robot: Robot,
        kinematics: ArmKinematics,
        *,
        config: ExecutorConfig | None = None,
        vmp: VMP | None = None,
    ) -> None:
        self.robot = robot
        self.kinematics = kinematics
        self.config = config if config is not None else ExecutorConfig()
        self.vmp = vmp if vmp is not None else VMP().fit(placing_demonstration())
        self.motion = MotionPlanner(kinematics, self.config, self.vmp)

    def __repr__(self) -> str:
        return f"GraspExecutor(robot={self.robot!r}, config={self.config!r})"

    # --- the state machines ---------------------------------------------------------------------

    def execute(
        self,
        affordance: GraspAffordance,
        arm: Arm,
        *,
        target_box: BoxSpec,
        abort: Callable[[], bool] | None = None,
        on_phase: Callable[[Phase], None] | None = None,
        obstacles: SeenObstacles | None = None,
    ) -> ExecutionReport:
        """Grasp ``affordance`` with ``arm`` and place the object in ``target_box``.

        Re-plans from the TCP pose in ``affordance.labels`` (``T_robot_tcp``: how the hand turns
        and tilts) when they were made for this arm (``label_affordances``) and it still works,
        else plans the grasp here. Always ends with the hand open
        and the arm back at the joint positions it had when called.

        Args:
            affordance: The selected grasp, robot frame.
            arm: "right" or "left".
            target_box: Where to place the object (known prior, robot frame).
            abort: Polled every control tick; True stops the execution and recovers (in RETURN,
                the arm is on its way back already and the abort changes nothing).
            on_phase: Called with each phase as it is entered (RECOVER included).
            obstacles: What the camera saw, for planning a grasp that carries no labels.
        """
        run = self._start(arm, abort=abort, on_phase=on_phase)
        c = self.config
        contact = False
        plan: GraspPlan | None = None
        try:
            run.enter(Phase.PRE_POSE)
            reach = held_reach(affordance, obstacles, max_hang=c.max_hang)
            run.held = HeldObject(hang=reach, side=reach)
            plan = self._plan(run, affordance, obstacles, target_box)
            self._pre_pose(run, plan)
            run.enter(Phase.APPROACH)
            contact = self._approach(run, plan, close_height=c.close_height)
            run.enter(Phase.CLOSE)
            run.hand_closed = True
            self._close(run)
            T_closed = self.kinematics.fk(arm, run.q())
            run.enter(Phase.LIFT)
            self._lift(run)
            closure = self.robot.hand_closure(arm)
            if closure >= c.empty_closure:
                run.event("hand_empty", f"closure {closure:.3f} after the lift")
                raise PhaseFailure(
                    "missed", f"the hand is empty after the lift (closure {closure:.3f})"
                )
            run.event("lifted", f"closure {closure:.3f}")
            if c.look_after_lift:
                run.held, note = measure_held(
                    self.robot,
                    self.kinematics,
                    arm,
                    affordance,
                    obstacles,
                    held=run.held,
                    max_hang=c.max_hang,
                )
                if note is not None:
                    run.event("held", note)
            run.enter(Phase.TRANSPORT)
            as_it_lay = (
                None
                if run.held.seen is not None
                else held_as_it_lay(affordance, obstacles, T_closed)
            )
            self._transport(run, target_box, as_it_lay)
            run.enter(Phase.RELEASE)
            self._release(run)
            run.enter(Phase.RETURN)
            try:
                self._go_back(run)
            except PhaseFailure as trouble:
                # The object is placed; a way back that needs the recovery's fallbacks does not
                # make the grasp a failure.
                run.event("failure", trouble.detail)
                returned = self._recover(run)
                return run.report(
                    Phase.RETURN,
                    aborted=False,
                    outcome="placed",
                    reason=None,
                    detail=f"placed; the way back needed recovery: {trouble.detail}",
                    contact=contact,
                    plan=plan,
                    returned=returned,
                )
        except PhaseFailure as stop:
            return self._stopped(run, stop, contact=contact, plan=plan)
        return run.report(
            Phase.RETURN,
            aborted=False,
            outcome="placed",
            reason=None,
            detail=None,
            contact=contact,
            plan=plan,
            returned=run.at_initial(),
        )

    def pull(
        self,
        plan: PullPlan,
        *,
        abort: Callable[[], bool] | None = None,
        on_phase: Callable[[Phase], None] | None = None,
    ) -> ExecutionReport:
        """Press the open palm on an object and drag it (see ``PullAffordance``), then return.

        Pre-pose and guarded approach as for a grasp, a further ``press_depth`` down to load
        the contact, the drag at ``drag_speed``, straight up and back. The drag stops early (not
        a failure) when the wrist force changes by more than ``drag_force``. Ends with the arm at
        the joint positions it had when called.

        Args:
            plan: From ``plan_pull``, for one of the robot's arms.
            abort: Polled every control tick; True stops the pull and recovers.
            on_phase: Called with each phase as it is entered.
        """
        run = self._start(plan.arm, abort=abort, on_phase=on_phase)
        contact = False
        try:
            run.enter(Phase.PRE_POSE)
            self._pre_pose(run, plan.press)
            run.enter(Phase.APPROACH)
            contact = self._approach(run, plan.press)
            if not contact:
                raise PhaseFailure("missed", "the palm met nothing to press on")
            run.enter(Phase.DRAG)
            press_and_drag(run, self.motion, plan)
            run.enter(Phase.RETURN)
            self._go_back(run)
        except PhaseFailure as stop:
            return self._stopped(run, stop, contact=contact, plan=plan.press)
        return run.report(
            Phase.RETURN,
            aborted=False,
            outcome="pulled",
            reason=None,
            detail=None,
            contact=contact,
            plan=plan.press,
            returned=run.at_initial(),
        )

    def _start(
        self,
        arm: Arm,
        *,
        abort: Callable[[], bool] | None,
        on_phase: Callable[[Phase], None] | None,
    ) -> Run:
        if arm not in self.robot.arms:
            raise ExecutionError(f"the robot has no {arm!r} arm; it has {self.robot.arms}")
        return Run(self.robot, self.kinematics, self.config, arm, abort=abort, on_phase=on_phase)

    def _stopped(
        self, run: Run, stop: PhaseFailure, *, contact: bool, plan: GraspPlan | None
    ) -> ExecutionReport:
        """After an abort or a failure: recover (hand open, arm back) and report it."""
        phase = run.phase
        run.event("abort" if stop.code == "aborted" else "failure", stop.detail)
        returned = self._recover(run)
        return run.report(
            phase,
            aborted=stop.code == "aborted",
            outcome="aborted" if stop.code == "aborted" else "failed",
            reason=stop.code,
            detail=stop.detail,
            contact=contact,
            plan=plan,
            returned=returned,
        )

    # --- phases ---------------------------------------------------------------------------------

    def _plan(
        self,
        run: Run,
        affordance: GraspAffordance,
        obstacles: SeenObstacles | None,
        target_box: BoxSpec,
    ) -> GraspPlan:
        """Plan the grasp; park the idle arm first when it would be in the way."""

        def plan_with(q_other: NDArray[np.float64], *, raise_on_failure: bool) -> GraspPlan:
            return self.motion.grasp(
                affordance,
                obstacles,
                run.arm,
                q_current=run.q(),
                q_other=q_other,
                raise_on_failure=raise_on_failure,
            )

        if not (self.config.park_other_arm and run.has_other):
            return plan_with(run.q_other(), raise_on_failure=True)
        q_park = self.kinematics.park(run.other)
        # Infeasible even with the idle arm out of the way: fail before anything moves.
        plan_with(q_park, raise_on_failure=True)
        here = plan_with(run.q_other(), raise_on_failure=False)
        in_the_way = not here.feasible or (
            can_place(
                self.kinematics,
                run.arm,
                target_box,
                q_current=run.q(),
                q_other=run.q_other(),
            )
            is not None
        )
        if not in_the_way:
            return here
        run.event("parking", f"the {run.other} arm is in the way: {here.reason or 'transport'}")
        self._move_other(run, q_park, "parking the idle arm")
        return plan_with(run.q_other(), raise_on_failure=True)

    def _pre_pose(self, run: Run, plan: GraspPlan) -> None:
        """Joint-space to a pose above the pre-pose (at the safe height over the box if that
        pose is free, else lower), then straight down to the pre-pose."""
        T_above, q_above = self.motion.above_prepose(plan, run.state())
        run.follow(
            self.motion.joint_move(run.q(), q_above, "move above the grasp", run.state()),
            guard=run.collision_guard("moving to the pre-pose"),
        )
        if T_above.translation[2] > plan.T_robot_tcp_prepose.translation[2] + 1e-3:
            # From the planned pose, not the measured one: servo errors would tilt the path.
            traj = self.motion.cartesian(
                T_above,
                plan.T_robot_tcp_prepose,
                run.q(),
                run.state(),
                v_max=self.config.max_tcp_speed / 2,
                what="descent to the pre-pose",
                q_goal=plan.q_prepose,
            )
            run.follow(traj, guard=run.collision_guard("descending to the pre-pose"))

    def _approach(self, run: Run, plan: GraspPlan, *, close_height: float | None = None) -> bool:
        """Guarded move towards the grasp; True when it stopped on contact. A grasp lower
        than ``close_height`` over the floor ends with the TCP that high (see
        ``ExecutorConfig.close_height``); None for a palm that must press (pulls)."""
        c = self.config
        run.hold(0.15)  # let the arm come to rest: a clean force reading to compare with
        f0 = run.mean_force()
        traj = self.motion.approach(plan, run.q(), run.state(), close_height=close_height)
        if traj is None:
            return False
        contact = {"hit": False}

        def guard() -> bool:
            df = float(np.linalg.norm(run.force() - f0))
            if df > c.contact_force:
                contact["hit"] = True
                run.event("contact", f"wrist force changed by {df:.1f} N")
                return True
            return False

        run.follow(traj, guard=guard)
        if contact["hit"]:
            run.hold(0.1)  # stop where the contact was felt: hold the measured joints
        else:
            run.event("contact", "no contact felt: reached the end of the approach")
        return bool(contact["hit"])

    def _close(self, run: Run) -> None:
        c = self.config
        q = run.q()
        ramp = max(1, round(c.close_time / c.control_dt))
        for k in range(1, ramp + 1):
            self.robot.set_hand(run.arm, k / ramp)
            run.tick(q)
        window = max(1, round(0.1 / c.control_dt))
        last = self.robot.hand_closure(run.arm)
        while True:
            for _ in range(window):
                run.tick(q)
            now = self.robot.hand_closure(run.arm)
            if abs(now - last) < c.close_still:
                break
            last = now
        run.event("closed", f"closure {now:.3f}")

    def _lift(self, run: Run) -> None:
        """Straight up by ``lift_height`` (at least to the safe height over the box), guarded
        once the object hangs from the hand."""
        traj = self.motion.lift(run.q(), run.state())
        if traj is None:
            return  # above the safe height already and blocked right away: transport from here
        # Guarded once the object hangs from the hand (its weight taken, the press on the pile
        # released): a lift that pulls what it holds against something (the other hand, a wall,
        # a neighbour it is caught on) stops instead of tearing on.
        armed: dict[str, Callable[[], bool]] = {}
        t_arm = self.robot.time() + _LIFT_GUARD_DELAY * traj.duration

        def guard() -> bool:
            if "collision" not in armed:
                if self.robot.time() < t_arm:
                    return False
                armed["collision"] = run.collision_guard("lift")
            return armed["collision"]()

        run.follow(traj, guard=guard)

    def _transport(
        self, run: Run, target_box: BoxSpec, as_it_lay: HeldObject | None = None
    ) -> None:
        """VMP from the lift to above the target box, through a via-point over the rims; if
        that path would hit something known (the other arm), a collision-free joint path.
        When neither exists for the held object as estimated, and ``as_it_lay`` is given (the
        object unseen after the lift, see ``held_as_it_lay``), planned again for that. A carry
        that bumps into something with the object still in the hand goes up and is planned
        again from there, once, instead of opening the hand where it is."""
        c = self.config

        def plan(state: ArmState, q_now: NDArray[np.float64]) -> list[Trajectory]:
            T_now = self.kinematics.fk(run.arm, q_now)
            poses = self.motion.place_poses(target_box, T_now.rotation(), q_now, state)
            failed: PhaseFailure | None = None
            for T_place, q_place in itertools.islice(poses, PLACE_POSES):
                if failed is not None:
                    run.event("replanned", f"{failed.detail}; another release pose")
                # The via-point clears the rims by the held object's reach if the arm gets
                # there, else by as much of it as it can; the joint path, blind to what the
                # hand holds, is last.
                traj, reason = self.motion.vmp_transport(T_now, T_place, q_now, state)
                if traj is not None:
                    return [traj]
                run.event("replanned", f"VMP path unusable ({reason}); joint path instead")
                try:
                    return self.motion.held_joint_transport(
                        q_now, T_now, T_place, q_place, target_box, state
                    )
                except PhaseFailure as failure:
                    if failure.code != "unreachable":
                        raise
                    failed = failure
            assert failed is not None  # place_poses raises when it has no pose at all
            raise failed

        try:
            trajs = plan(run.state(), run.q())
        except PhaseFailure as failure:
            if failure.code != "unreachable" or as_it_lay is None:
                raise
            run.event(
                "replanned",
                f"{failure.detail}; again with the object as it lay, rigid in the hand "
                f"(hang {as_it_lay.hang:.3f} m, was {run.held.hang:.3f} m)",
            )
            run.held = as_it_lay
            trajs = plan(run.state(), run.q())
        try:
            self._carry(run, trajs)
        except PhaseFailure as bump:
            if bump.code != "collided":
                raise
            # Opened here the object would fall wherever the bump happened, often outside
            # both boxes: back off upwards and carry it on along a path planned from there.
            run.event("replanned", f"{bump.detail}; up by {c.via_clearance:.2f} m, planned again")
            run.hold(0.2)
            z = self.kinematics.fk(run.arm, run.q()).translation[2] + c.via_clearance
            up = self.motion.rise(run.q(), run.state(), z)
            try:
                if up is not None:
                    self._carry(run, [up])
                trajs = plan(run.state(), run.q())
            except PhaseFailure as again:
                if again.code not in ("collided", "unreachable"):
                    raise  # an abort, or the object dropped on the way up
                raise bump from again
            self._carry(run, trajs)

    def _carry(self, run: Run, trajs: list[Trajectory]) -> None:
        """Follow ``trajs`` with the object in the hand, guarded against collisions (from the
        wrist force now) and against the hand becoming empty ("dropped")."""
        c = self.config
        collision = run.collision_guard("transport")

        def guard() -> bool:
            closure = self.robot.hand_closure(run.arm)
            if closure >= c.empty_closure:
                run.event("hand_empty", f"closure {closure:.3f} during transport")
                raise PhaseFailure(
                    "dropped", f"the hand became empty during transport ({closure:.3f})"
                )
            return collision()

        for part in trajs:
            run.follow(part, guard=guard)

    def _release(self, run: Run) -> None:
        c = self.config
        q = run.q()
        ramp = max(1, round(c.release_time / c.control_dt))
        start = self.robot.hand_closure(run.arm)
        for k in range(1, ramp + 1):
            self.robot.set_hand(run.arm, start * (1 - k / ramp))
            run.tick(q)
        self.robot.set_hand(run.arm, 0.0)
        run.hold(c.release_time, q)
        run.hand_closed = False
        run.event("released")

    def _move_other(self, run: Run, q_to: NDArray[np.float64], what: str) -> None:
        """Move the idle arm along a collision-free joint path; the working arm holds still."""
        if not run.has_other:
            return
        q_from = np.asarray(self.robot.arm_joint_positions(run.other), dtype=np.float64)
        if np.max(np.abs(q_to - q_from)) < self.config.joint_tolerance:
            return
        q_hold = run.q()
        traj = self.motion.idle_arm_move(run.other, q_from, q_to, q_other=q_hold, what=what)
        run.allow(traj.duration)
        t = 0.0
        dt = self.config.control_dt
        lag = self.config.idle_max_lag
        while t < traj.duration + 0.3:
            # The reference waits while the arm lags it by more than ``idle_max_lag``: a servo
            # that lags cuts corners off the planned path, into what the path went around.
            behind = np.max(np.abs(self.robot.arm_joint_positions(run.other) - traj.at(t)))
            if behind < lag or t >= traj.duration:
                t += dt
            else:
                run.allow(traj.duration - t)
            self.robot.set_arm_targets(run.other, traj.at(t))
            run.tick(q_hold)

    def _go_back(self, run: Run) -> None:
        """Straight up out of any box, then joint-space back to the initial joint positions."""
        c = self.config
        q = run.q()
        T_now = self.kinematics.fk(run.arm, q)
        p = T_now.translation
        z_safe = self.motion.safe_z(p, run.state())
        if p[2] < z_safe - 1e-3:
            T_up = SE3.from_rotation_and_translation(T_now.rotation(), [p[0], p[1], z_safe])
            try:
                run.follow(
                    self.motion.cartesian(
                        T_now, T_up, q, run.state(), v_max=c.lift_speed, what="retreat"
                    )
                )
            except PhaseFailure:
                if not run.recovering:
                    raise
                # Recovering: up as far as the arm gets, so that the joint move back does not
                # sweep the open hand through what it was touching.
                partial = self.motion.rise(run.q(), run.state(), z_safe)
                if partial is not None:
                    with contextlib.suppress(PhaseFailure):
                        run.follow(partial)
        try:
            run.follow(self.motion.joint_move(run.q(), run.q_initial, "return", run.state()))
        except PhaseFailure:
            if not run.recovering:
                raise
            # Last resort on the way back: the direct joint move, unchecked.
            run.follow(straight_joint_move(run.q(), run.q_initial))
        if run.q_initial_other is not None and c.park_other_arm:
            try:
                self._move_other(run, run.q_initial_other, "bringing the idle arm back")
            except PhaseFailure:
                if not run.recovering:
                    raise
        run.event("returned", f"joint error {run.joint_error():.4f} rad")

    def _recover(self, run: Run) -> bool:
        """Open the hand, get out of the box, return to the initial pose; True when back."""
        run.recovering = True
        run.enter(Phase.RECOVER)
        try:
            self.robot.set_hand(run.arm, 0.0)
            run.hold(self.config.release_time)  # stop where it is while the fingers open
            run.hand_closed = False
            self._go_back(run)
        except PhaseFailure as stop:
            run.event("failure", f"recovery: {stop.detail}")
        return run.at_initial()
