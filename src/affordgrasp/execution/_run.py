"""One execution in progress (a grasp or a pull) and its control loop.

A :class:`Run` streams joint position targets to the working arm every ``control_dt``, polls
``abort`` and checks the phase's timeout at each tick (either unwinds the phase with a
``PhaseFailure``), and keeps the events that go into the ``ExecutionReport``. It also holds
what changes during the execution: the phase, whether the hand has closed and what it holds,
and the joint positions to return to.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from affordgrasp.execution._config import ExecutorConfig, Phase
from affordgrasp.execution._feasibility import GraspPlan
from affordgrasp.execution._held import HeldObject
from affordgrasp.execution._kinematics import ArmKinematics
from affordgrasp.execution._motion import ArmState
from affordgrasp.execution._report import (
    ExecutionEvent,
    ExecutionReport,
    FailureCode,
    PhaseFailure,
)
from affordgrasp.execution._trajectory import Trajectory
from affordgrasp.robot import Arm, Robot


class Run:
    """One execution with ``arm``, from the moment it starts.

    Args:
        robot: The robot it runs on.
        kinematics: The robot's self-model (for the other arm's home on a one-armed robot).
        config: Control tick, tolerances and phase timeouts.
        arm: The working arm.
        abort: Polled every control tick; True unwinds the phase with "aborted" (not while
            recovering, nor in RETURN).
        on_phase: Called with each phase as it is entered.

    Attributes:
        phase: The phase entered last.
        recovering: On the way back after an abort or a failure.
        hand_closed: The hand has closed (and not opened since).
        held: How far what the hand holds reaches from the TCP.
        events: What happened, in order.
        q_initial: (8,) the working arm's joint positions at the start, rad.
        q_initial_other: (8,) the other arm's, rad; None when the robot has no other arm.
    """

    def __init__(
        self,
        robot: Robot,
        kinematics: ArmKinematics,
        config: ExecutorConfig,
        arm: Arm,
        *,
        abort: Callable[[], bool] | None,
        on_phase: Callable[[Phase], None] | None,
    ) -> None:
        self.robot = robot
        self.kinematics = kinematics
        self.config = config
        self.arm: Arm = arm
        self.other: Arm = "left" if arm == "right" else "right"
        self._abort = abort
        self._on_phase = on_phase
        self.events: list[ExecutionEvent] = []
        self.phase = Phase.PRE_POSE
        self.recovering = False
        self.hand_closed = False
        self.held = HeldObject()
        self.q_commanded: NDArray[np.float64] | None = None  # the last joint targets sent
        self._t_start = robot.time()
        self._deadline = np.inf
        self.q_initial = robot.arm_joint_positions(arm)
        self.has_other = self.other in robot.arms
        self.q_initial_other = robot.arm_joint_positions(self.other) if self.has_other else None

    def __repr__(self) -> str:
        return f"Run(arm={self.arm!r}, phase={self.phase!s}, events={len(self.events)})"

    # --- bookkeeping --------------------------------------------------------------------------

    def enter(self, phase: Phase) -> None:
        """Enter ``phase``: its timeout starts now."""
        self.phase = phase
        self._deadline = self.robot.time() + self.config.phase_timeouts[phase]
        self.event("phase", str(phase))
        if self._on_phase is not None:
            self._on_phase(phase)

    def event(self, kind: str, detail: str = "") -> None:
        t = self.robot.time() - self._t_start
        self.events.append(ExecutionEvent(t, self.phase, kind, detail))

    def allow(self, duration: float) -> None:
        """Give a planned move of ``duration`` s (and 2 s more) the time it takes: a long move
        may outlast the phase's timeout, which is for moves that hang."""
        self._deadline = max(self._deadline, self.robot.time() + duration + 2.0)

    def report(
        self,
        phase: Phase,
        *,
        aborted: bool,
        outcome: Literal["placed", "pulled", "failed", "aborted"],
        reason: FailureCode | None,
        detail: str | None,
        contact: bool,
        plan: GraspPlan | None,
        returned: bool,
    ) -> ExecutionReport:
        return ExecutionReport(
            phase_reached=phase,
            aborted=aborted,
            outcome_hint=outcome,
            reason=reason,
            duration_s=self.robot.time() - self._t_start,
            events=tuple(self.events),
            arm=self.arm,
            detail=detail,
            contact=contact,
            T_robot_tcp_grasp=None if plan is None else plan.T_robot_tcp_grasp,
            returned=returned,
            held_reach=self.held.seen,
        )

    # --- what the robot senses ----------------------------------------------------------------

    def q(self) -> NDArray[np.float64]:
        """(8,) the working arm's measured joint positions, rad."""
        return np.asarray(self.robot.arm_joint_positions(self.arm), dtype=np.float64)

    def q_other(self) -> NDArray[np.float64]:
        """(8,) the other arm's measured joint positions (its home if there is none), rad."""
        if self.other not in self.robot.arms:
            return self.kinematics.home(self.other)
        return np.asarray(self.robot.arm_joint_positions(self.other), dtype=np.float64)

    def force(self) -> NDArray[np.float64]:
        """(3,) the wrist force, N, robot frame."""
        out: NDArray[np.float64] = np.asarray(self.robot.wrist_wrench(self.arm), float)[:3]
        return out

    def path_tolerance(self) -> float:
        # Once the hand has closed on an object it may have been pushed off its planned pose:
        # small overlaps of the planned way out are tolerated then (the F/T sensor guards).
        return self.config.path_tolerance if self.hand_closed or self.recovering else 0.0

    def state(self) -> ArmState:
        """What the motion planner needs to know of the arm now."""
        return ArmState(
            arm=self.arm,
            q_other=self.q_other(),
            hand_closed=self.hand_closed,
            tolerance=self.path_tolerance(),
            held=self.held,
        )

    def joint_error(self) -> float:
        """Largest joint distance of the working arm from ``q_initial``, rad."""
        return float(np.max(np.abs(self.q() - self.q_initial)))

    def at_initial(self) -> bool:
        return self.joint_error() < self.config.joint_tolerance

    # --- control ticks ------------------------------------------------------------------------

    def tick(self, q_target: NDArray[np.float64] | None = None) -> None:
        """One control tick: send the targets, let time pass, poll abort, check the timeout."""
        if q_target is not None:
            self.robot.set_arm_targets(self.arm, q_target)
            self.q_commanded = np.asarray(q_target, dtype=np.float64)
        self.robot.wait(self.config.control_dt)
        abortable = not self.recovering and self.phase != Phase.RETURN
        if abortable and self._abort is not None and self._abort():
            raise PhaseFailure("aborted", f"aborted by the operator during {self.phase}")
        if self.robot.time() > self._deadline:
            raise PhaseFailure(
                "timeout",
                f"{self.phase} took longer than {self.config.phase_timeouts[self.phase]} s",
            )

    def follow(
        self,
        traj: Trajectory,
        *,
        guard: Callable[[], bool] | None = None,
        settle: bool = True,
    ) -> bool:
        """Stream ``traj``; ``guard`` (called every tick) returns True to stop early.

        Returns True when the guard stopped the move.
        """
        dt = self.config.control_dt
        self.allow(traj.duration)
        t = 0.0
        while t < traj.duration:
            t += dt
            self.tick(traj.at(t))
            if guard is not None and guard():
                return True
        if settle:
            self.settle(traj.q[-1], guard=guard)
        return False

    def settle(
        self, q_target: NDArray[np.float64], *, guard: Callable[[], bool] | None = None
    ) -> None:
        """Hold ``q_target`` until the joints are within tolerance (at most 1 s)."""
        for _ in range(round(1.0 / self.config.control_dt)):
            if np.max(np.abs(self.q() - q_target)) < self.config.joint_tolerance / 2:
                return
            self.tick(q_target)
            if guard is not None and guard():
                return

    def hold(self, duration: float, q_target: NDArray[np.float64] | None = None) -> None:
        """Hold ``q_target`` (default: where the arm is now) for ``duration`` s."""
        q = self.q() if q_target is None else q_target
        for _ in range(max(1, round(duration / self.config.control_dt))):
            self.tick(q)

    def mean_force(
        self, q_target: NDArray[np.float64] | None = None, n: int = 5
    ) -> NDArray[np.float64]:
        """(3,) the wrist force, N, averaged over ``n`` ticks holding ``q_target`` (None: no new
        targets): a reference to compare with, not one reading that may be a spike."""
        samples = []
        for _ in range(n):
            self.tick(q_target)
            samples.append(self.force())
        out: NDArray[np.float64] = np.mean(samples, axis=0)
        return out

    def collision_guard(self, what: str) -> Callable[[], bool]:
        """A guard that fails with "collided" when the wrist force changes by more than
        ``collision_force`` from its reading now."""
        f0 = self.force()
        limit = self.config.collision_force

        def guard() -> bool:
            df = float(np.linalg.norm(self.force() - f0))
            if df > limit:
                raise PhaseFailure("collided", f"{what}: wrist force changed by {df:.1f} N")
            return False

        return guard
