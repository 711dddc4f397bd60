"""How the executor runs: its phases and its configuration (speeds, thresholds, timeouts)."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from affordgrasp.errors import InputError
from affordgrasp.execution._placing import SAFE_HEIGHT


class Phase(enum.StrEnum):
    """Phases of one grasp execution, in order; RECOVER is the way back after an abort or a
    failure. A pull goes PRE_POSE, APPROACH, DRAG, RETURN."""

    PRE_POSE = "pre_pose"
    APPROACH = "approach"
    CLOSE = "close"
    LIFT = "lift"
    TRANSPORT = "transport"
    RELEASE = "release"
    RETURN = "return"
    RECOVER = "recover"
    DRAG = "drag"  # pulls only: the pressed palm drags an object (after APPROACH)


@dataclass(frozen=True, kw_only=True)
class ExecutorConfig:
    """How grasps are executed. Times in s of robot time, distances in m, speeds in m/s.

    Attributes:
        control_dt: One control tick: targets are streamed and ``abort`` polled this often.
        prepose_offset: Height of the pre-pose above the grasp (along the robot's z).
        safe_height: Height above a box's rim at which the hand (and the wrist behind it)
            moves freely between boxes. The default is the feasibility module's
            ``SAFE_HEIGHT``, which ``plan_grasp`` (the hand's way down) and ``can_place`` use
            whatever this is.
        max_tcp_speed: Peak TCP speed of free moves.
        max_tcp_rotation_speed: Peak TCP rotation speed of free moves, rad/s.
        max_joint_speed: Peak joint speed of any move, rad/s.
        approach_speed: TCP speed of the guarded approach.
        approach_overshoot: How far past the grasp centre the approach may go before closing.
        floor_clearance: The approach never takes the TCP lower than this above the floor of
            the box it is in (negative: it aims below the floor, and only the force stops it).
        close_height: The approach to a grasp whose centre is lower than this over the floor
            of the box it is in ends with the TCP this high (or on contact before), m; None:
            down to the grasp centre plus ``approach_overshoot``, like any grasp. Closing so
            high, the fingertips sweep along the floor against the object's sides instead of
            stalling on the floor at once (the hand alone's trials are in docs/results.md).
        contact_force: Change of the wrist force (N) from its reading at the start of the
            approach that counts as contact.
        collision_force: Change of the wrist force (N) during a free move that counts as an
            unexpected collision.
        close_time: Duration of the closure ramp from open to closed.
        close_still: The fingers count as stopped when the closure changes less than this in
            0.1 s.
        lift_height: How far the grasped object is lifted straight up.
        lift_speed: Peak TCP speed of the lift.
        empty_closure: A closed hand at or above this closure holds nothing. Closed on
            nothing, the least closed finger group reads 0.989-0.995; pinching a thin edge
            between the fingertips and the thumb it reads 0.970-0.974 (docs/results.md).
        via_clearance: Height of the transport's via-point above the higher end point.
        press_depth: On a pull, how far at most the TCP goes on down after the palm met the
            object, m: the servos' stiffness turns it into the normal force that drags by
            friction.
        press_force: The press stops sooner, once the wrist force has grown by this much
            from the touch, N: enough to drag an object of about 2 kg by the hand's friction
            (twice the box floor's), and far below the hundred-odd newtons at which the arm
            stalls on the object it presses.
        drag_speed: TCP speed of a pull's drag, m/s.
        drag_force: Change of the wrist force (N) from the loaded press that stops a drag: the
            object met a wall or another object.
        max_hang: Cap on how far a held object may reach below the hand, m. While the hand is
            closed the safe heights, the transport's via-point and the release height grow by
            the object's reach: until the lift, its seen points' largest distance from the
            grasp centre (an object held at one end can swing down by its whole length).
        look_after_lift: After the lift, measure how far the held object really reaches below
            and beside the hand from one camera frame (its points above the source box's rim,
            near the hand, the robot's own body filtered out), as a person glances at what
            they hold before carrying it. An object seen reaching down to the rim may reach
            further: the estimate from before the grasp stays then.
        release_time: Time the hand takes to open, and the wait after it.
        joint_tolerance: A move has arrived when every joint is this close to its target, rad.
        path_tolerance: Once the hand has closed (or while recovering, and in the guarded
            approach), planned paths may overlap the known obstacles by this much, m: contact
            may have pushed the hand off its planned pose, and the wrist sensor guards real
            contact.
        park_other_arm: When the idle arm is in the way of the grasp, lift or transport, move
            it to its park pose (``ArmKinematics.park``) first and back at the end: at home
            each hand is in the other arm's way over the boxes.
        idle_joint_speed: Peak joint speed of the idle arm's park moves, rad/s (no payload).
        idle_max_lag: The idle arm's reference waits while the arm lags it by more than this
            on any joint, rad: its way home from the park pose passes the target box, and a
            lagging servo cuts the planned path's corners into the box's wall.
        motion_clearance: Joint-space moves keep this far from the robot and the known boxes
            away from their end points, m: the servos lag and cut corners at speed.
        phase_timeouts: Longest time each phase may take, s (name -> s).
    """

    control_dt: float = 0.01
    prepose_offset: float = 0.12
    safe_height: float = SAFE_HEIGHT
    max_tcp_speed: float = 0.4
    max_tcp_rotation_speed: float = 1.5
    max_joint_speed: float = 1.5
    approach_speed: float = 0.04
    approach_overshoot: float = 0.03
    floor_clearance: float = 0.006
    close_height: float | None = 0.04
    contact_force: float = 4.0
    collision_force: float = 30.0
    close_time: float = 0.6
    close_still: float = 0.003
    lift_height: float = 0.22
    lift_speed: float = 0.2
    empty_closure: float = 0.985
    via_clearance: float = 0.05
    max_hang: float = 0.35
    look_after_lift: bool = True
    press_depth: float = 0.015
    press_force: float = 60.0
    drag_speed: float = 0.05
    drag_force: float = 80.0
    release_time: float = 0.4
    joint_tolerance: float = 0.02
    path_tolerance: float = 0.01
    park_other_arm: bool = True
    idle_joint_speed: float = 2.5
    idle_max_lag: float = 0.04
    motion_clearance: float = 0.015
    phase_timeouts: Mapping[str, float] = field(
        default_factory=lambda: {
            Phase.PRE_POSE: 12.0,
            Phase.APPROACH: 10.0,
            Phase.CLOSE: 4.0,
            Phase.LIFT: 6.0,
            Phase.TRANSPORT: 15.0,
            Phase.RELEASE: 3.0,
            Phase.RETURN: 15.0,
            Phase.RECOVER: 20.0,
            Phase.DRAG: 10.0,
        }
    )

    def __post_init__(self) -> None:
        positive = (
            "control_dt",
            "max_tcp_speed",
            "max_tcp_rotation_speed",
            "max_joint_speed",
            "approach_speed",
            "contact_force",
            "collision_force",
            "close_time",
            "lift_speed",
            "release_time",
            "joint_tolerance",
            "idle_joint_speed",
            "idle_max_lag",
            "drag_speed",
            "drag_force",
            "press_force",
        )
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"ExecutorConfig.{name} must be > 0, got {v}")
        non_negative = (
            "prepose_offset",
            "safe_height",
            "approach_overshoot",
            "close_still",
            "lift_height",
            "via_clearance",
            "path_tolerance",
            "motion_clearance",
            "max_hang",
            "press_depth",
        )
        for name in non_negative:
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"ExecutorConfig.{name} must be >= 0, got {v}")
        if self.close_height is not None and not (
            np.isfinite(self.close_height) and self.close_height >= 0
        ):
            raise InputError(f"ExecutorConfig.close_height must be None or >= 0 m, got {self}")
        if not (np.isfinite(self.floor_clearance) and self.floor_clearance >= -0.05):
            raise InputError(f"ExecutorConfig.floor_clearance must be >= -0.05 m, got {self}")
        if not 0 < self.empty_closure <= 1:
            raise InputError(f"ExecutorConfig.empty_closure must be in (0, 1], got {self}")
        for phase in Phase:
            t = self.phase_timeouts.get(phase)
            if t is None or not t > 0:
                raise InputError(f"ExecutorConfig.phase_timeouts needs a positive {phase!s}")
