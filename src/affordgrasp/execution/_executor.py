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
  becomes empty on the way "dropped" the object.
- RELEASE: the hand opens over the target box.
- RETURN: back to the joint positions the arm had when ``execute`` was called (and the idle
  arm to its own, if it was parked).

An abort (the ``abort`` callable, polled every tick) or a failure in any phase opens the hand,
lifts it straight out of the box it is in and returns the arm to its initial pose.

Everything the executor decides from is what a real robot has: joint positions, its own
kinematics (``ArmKinematics``), the wrist F/T sensor, the hand closure and the known boxes.
Motions are joint position targets streamed every ``control_dt``, computed by mink IK along
Cartesian paths before each move starts (so an unreachable path fails before it is driven).
"""

from __future__ import annotations

import enum
import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from affordgrasp.affordances import GraspAffordance
from affordgrasp.errors import AffordgraspError, InputError
from affordgrasp.execution._feasibility import (
    SAFE_HEIGHT,
    GraspPlan,
    PullPlan,
    SeenObstacles,
    can_place,
    find_place_pose,
    plan_grasp,
    tcp_pose_from_labels,
)
from affordgrasp.execution._kinematics import ArmKinematics, rotation_angle
from affordgrasp.execution._vmp import VMP
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.perception import self_filter
from affordgrasp.robot import Arm, Robot


def _resample_joint_path(
    waypoints: NDArray[np.float64], step: float = 0.03
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """A joint polyline (K, 8) resampled every ``step`` rad of the largest joint move, for
    timing and streaming: the samples, their normalised path parameter s in [0, 1], and the
    path's length in rad of the largest joint move per segment."""
    q_path = [waypoints[0]]
    for a, b in itertools.pairwise(waypoints):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        q_path += [a + (k / n) * (b - a) for k in range(1, n + 1)]
    q = np.asarray(q_path)
    steps = np.max(np.abs(np.diff(q, axis=0)), axis=1) if len(q) > 1 else np.zeros(0)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    length = float(s[-1])
    s = s / length if length > 0 else np.linspace(0.0, 1.0, len(q))
    return q, s, length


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


# What the robot can tell by itself went wrong (``ExecutionReport.reason``).
FAILURE_CODES = ("missed", "dropped", "collided", "unreachable", "timeout", "aborted")
FailureCode = Literal["missed", "dropped", "collided", "unreachable", "timeout", "aborted"]


@dataclass(frozen=True, kw_only=True)
class ExecutorConfig:
    """How grasps are executed. Times in s of robot time, distances in m, speeds in m/s.

    Attributes:
        control_dt: One control tick: targets are streamed and ``abort`` polled this often.
        prepose_offset: Height of the pre-pose above the grasp (along the robot's z).
        safe_height: Height above a box's rim at which the hand (and the wrist behind it)
            moves freely between boxes.
        max_tcp_speed: Peak TCP speed of free moves.
        max_tcp_rotation_speed: Peak TCP rotation speed of free moves, rad/s.
        max_joint_speed: Peak joint speed of any move, rad/s.
        approach_speed: TCP speed of the guarded approach.
        approach_overshoot: How far past the grasp centre the approach may go before closing.
        floor_clearance: The approach never takes the TCP lower than this above the floor of
            the box it is in (negative: it aims below the floor, and only the force stops it).
        close_height: The approach to a grasp whose centre is lower than this over the floor
            of the box it is in ends with the TCP this high (or on contact before), m; None:
            down to the grasp centre plus ``approach_overshoot``, like any grasp. The hand
            alone (``bench/bench_hand.py``), turned -15°, lifted a 12 mm plate lying flat,
            both ways round a bracket's 2.3 cm standing leg, a cable canal and a 3 cm pipe
            with its TCP 4 cm up, 3 of 3 offsets each; closing 1 cm up (where a guarded
            approach to such a grasp stops on the floor) it lifted 1, 3 and 0 of 3 of the
            plate and the bracket's two ways round.
        contact_force: Change of the wrist force (N) from its reading at the start of the
            approach that counts as contact.
        collision_force: Change of the wrist force (N) during a free move that counts as an
            unexpected collision.
        close_time: Duration of the closure ramp from open to closed.
        close_still: The fingers count as stopped when the closure changes less than this in
            0.1 s.
        lift_height: How far the grasped object is lifted straight up.
        lift_speed: Peak TCP speed of the lift.
        empty_closure: A closed hand at or above this closure holds nothing.
        place_height: TCP height above the target box's rim where the object is released.
        via_clearance: Height of the transport's via-point above the higher end point.
        press_depth: On a pull, how far the TCP goes on down after the palm met the object,
            m: the servos' stiffness turns it into the normal force that drags by friction.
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
        idle_joint_speed: Peak joint speed of the idle arm's park moves, rad/s (no payload,
            away from the boxes).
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
    empty_closure: float = 0.97
    place_height: float = 0.08
    via_clearance: float = 0.05
    max_hang: float = 0.35
    look_after_lift: bool = True
    press_depth: float = 0.015
    drag_speed: float = 0.05
    drag_force: float = 80.0
    release_time: float = 0.4
    joint_tolerance: float = 0.02
    path_tolerance: float = 0.01
    park_other_arm: bool = True
    idle_joint_speed: float = 2.5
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
            "drag_speed",
            "drag_force",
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
            "place_height",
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


@dataclass(frozen=True)
class ExecutionEvent:
    """Something that happened during an execution.

    Attributes:
        time_s: Robot time since ``execute`` started, s.
        phase: The phase it happened in.
        kind: "phase", "parking", "contact", "closed", "lifted", "replanned", "hand_empty",
            "released", "abort", "failure", "returned".
        detail: Human-readable details.
    """

    time_s: float
    phase: Phase
    kind: str
    detail: str = ""


@dataclass(frozen=True)
class ExecutionReport:
    """How one grasp execution went, as the robot itself can tell.

    Attributes:
        phase_reached: The last phase entered before the end (or the abort/failure).
        aborted: The operator (``abort``) stopped it.
        outcome_hint: "placed" when the robot believes it placed an object ("pulled" when it
            dragged one, for a pull), else "failed" or "aborted". The referee judges from where
            objects really are.
        reason: A code from :data:`FAILURE_CODES` ("missed", "dropped", "collided",
            "unreachable", "timeout", "aborted"), None when placed.
        duration_s: Robot time from the call to the arm being back, s.
        events: What happened, in order.
        arm: The arm used.
        detail: Human-readable explanation of a failure.
        contact: The approach stopped on contact (else at its end).
        T_robot_tcp_grasp: The TCP pose the grasp was executed with (None if unplanned).
        returned: The arm is back at its initial joint positions (within tolerance).
        held_reach: How far the held object reached below and beside the TCP as the camera
            saw it after the lift, m (``look_after_lift``); None when not measured.
    """

    phase_reached: Phase
    aborted: bool
    outcome_hint: Literal["placed", "pulled", "failed", "aborted"]
    reason: FailureCode | None
    duration_s: float
    events: tuple[ExecutionEvent, ...]
    arm: Arm
    detail: str | None = None
    contact: bool = False
    T_robot_tcp_grasp: SE3 | None = None
    returned: bool = True
    held_reach: tuple[float, float] | None = None

    @property
    def placed(self) -> bool:
        return self.outcome_hint == "placed"


class ExecutionError(AffordgraspError):
    """An execution could not even start (wrong arm, robot without that arm)."""


class _PhaseFailure(Exception):  # noqa: N818 - control flow inside the executor, never raised out
    """Unwinds a phase into recovery."""

    def __init__(self, code: FailureCode, detail: str) -> None:
        super().__init__(detail)
        self.code: FailureCode = code
        self.detail = detail


@dataclass(frozen=True)
class _Trajectory:
    """Joint positions (N, 8), rad, at times (N,), s, from the start of a move."""

    times: NDArray[np.float64]
    q: NDArray[np.float64]

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def at(self, t: float) -> NDArray[np.float64]:
        if t <= 0:
            return self.q[0]
        if t >= self.times[-1]:
            return self.q[-1]
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        u = (t - self.times[k]) / (self.times[k + 1] - self.times[k])
        out: NDArray[np.float64] = (1 - u) * self.q[k] + u * self.q[k + 1]
        return out


def _min_jerk(s: NDArray[np.float64]) -> NDArray[np.float64]:
    out: NDArray[np.float64] = 10 * s**3 - 15 * s**4 + 6 * s**5
    return out


# Peak speed of a minimum-jerk profile, relative to the mean speed.
_MIN_JERK_PEAK = 15.0 / 8.0

# Margin, m, by which a held object's reach must clear a known box's wall (``_held_clash``).
_HELD_MARGIN = 0.02

# Share of the lift's duration after which it is guarded against collisions (the reading then
# is the reference: the object's weight is taken by then).
_LIFT_GUARD_DELAY = 0.4


# At most this many of the held object's seen points are carried along a path check.
_HELD_SAMPLES = 200

# How far from the TCP a lifted object's points are looked for (``held_points``), m: beyond
# ``max_hang`` by a little, short of the robot's torso behind the box.
_HELD_RADIUS = 0.4


def held_points(
    points_robot: NDArray[np.float64],
    tcp: NDArray[np.float64],
    *,
    rim_z: float,
    radius: float = _HELD_RADIUS,
    min_points: int = 20,
) -> NDArray[np.float64] | None:
    """The points of a lifted object in one frame, robot frame, m, or None when not all of it
    can be seen.

    The object's points are those within ``radius`` of the TCP and more than 1 cm above the
    rim of the box it was lifted from (the pile and the box stay below; the robot's own body
    is filtered out beforehand).

    Args:
        points_robot: (N, 3) points of one frame, robot frame, m, the robot's body removed.
        tcp: (3,) TCP position, robot frame, m.
        rim_z: Height of the rim of the box below the hand, m.
        radius: Largest distance from the TCP at which points count as the held object, m.
        min_points: Fewer points than this near the hand: nothing is measured.

    Returns:
        (M, 3) points; None when fewer than ``min_points`` are seen or the object reaches down
        to the rim, where the rest of it is hidden.
    """
    pts = np.asarray(points_robot, dtype=np.float64).reshape(-1, 3)
    tcp = np.asarray(tcp, dtype=np.float64)
    cut = rim_z + 0.01
    near = pts[(pts[:, 2] > cut) & (np.linalg.norm(pts - tcp, axis=1) < radius)]
    if len(near) < min_points or float(near[:, 2].min()) < cut + 0.015:
        return None
    return near


def held_extent(held: NDArray[np.float64], tcp: NDArray[np.float64]) -> tuple[float, float]:
    """How far a lifted object reaches below and beside the hand.

    Args:
        held: (M, 3) the object's points (:func:`held_points`), robot frame, m.
        tcp: (3,) TCP position, robot frame, m.

    Returns:
        (below, beside): the lowest point's depth under the TCP and the largest horizontal
        distance of a point from it, m.
    """
    pts = np.asarray(held, dtype=np.float64).reshape(-1, 3)
    tcp = np.asarray(tcp, dtype=np.float64)
    beside = float(np.max(np.linalg.norm(pts[:, :2] - tcp[:2], axis=1)))
    return max(0.0, float(tcp[2] - pts[:, 2].min())), beside


def wall_crossing(
    box: BoxSpec, points_robot: NDArray[np.float64], *, wall: float, margin: float
) -> NDArray[np.bool_]:
    """(N,) points that would be in or within ``margin`` of one of ``box``'s side walls
    (``wall`` thick, outside its inner volume) below its rim plus ``margin``."""
    local = box.to_box_frame(points_robot)
    half = np.asarray(box.size) / 2
    ax, ay = np.abs(local[:, 0]), np.abs(local[:, 1])
    in_outer = (ax < half[0] + wall + margin) & (ay < half[1] + wall + margin)
    in_inner = (ax < half[0] - margin) & (ay < half[1] - margin)
    height = (local[:, 2] < half[2] + margin) & (local[:, 2] > -half[2] - wall - margin)
    out: NDArray[np.bool_] = in_outer & ~in_inner & height
    return out


def placing_demonstration(n: int = 200) -> NDArray[np.float64]:
    """(n, 3) demonstration of a placing motion, m: lift, carry 0.6 m aside, lower by 5 cm.

    The VMP keeps its shape (a smooth arc) and generalises start, goal and the via-point.
    """
    s = np.linspace(0.0, 1.0, n)
    carry = _min_jerk(s)
    x = 0.1 * carry
    y = -0.6 * carry
    z = -0.05 * carry + 0.12 * np.sin(np.pi * s) ** 2
    return np.stack([x, y, z], axis=1)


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
        self._reset(arm="right", abort=None, on_phase=None)

    def __repr__(self) -> str:
        return f"GraspExecutor(robot={self.robot!r}, config={self.config!r})"

    # --- the state machine ----------------------------------------------------------------------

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

        Uses the pose and joint seeds in ``affordance.labels`` when they were made for this
        arm (``label_affordances``), else plans the grasp here. Always ends with the hand open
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
        if arm not in self.robot.arms:
            raise ExecutionError(f"the robot has no {arm!r} arm; it has {self.robot.arms}")
        self._reset(arm=arm, abort=abort, on_phase=on_phase)
        c = self.config
        contact = False
        plan: GraspPlan | None = None
        try:
            self._enter(Phase.PRE_POSE)
            self._hang = self._hang_side = self._held_reach(affordance, obstacles)
            plan = self._plan(affordance, obstacles, target_box)
            self._pre_pose(plan)
            self._enter(Phase.APPROACH)
            contact = self._approach(plan, close_height=c.close_height)
            self._enter(Phase.CLOSE)
            self._hand_closed = True
            self._close()
            self._enter(Phase.LIFT)
            self._lift()
            closure = self.robot.hand_closure(arm)
            if closure >= c.empty_closure:
                self._event("hand_empty", f"closure {closure:.3f} after the lift")
                raise _PhaseFailure(
                    "missed", f"the hand is empty after the lift (closure {closure:.3f})"
                )
            self._event("lifted", f"closure {closure:.3f}")
            if c.look_after_lift:
                self._measure_held(affordance, obstacles)
            self._enter(Phase.TRANSPORT)
            self._transport(target_box)
            self._enter(Phase.RELEASE)
            self._release()
            self._enter(Phase.RETURN)
            try:
                self._go_back()
            except _PhaseFailure as trouble:
                # The object is placed; a way back that needs the recovery's fallbacks does not
                # make the grasp a failure.
                self._event("failure", trouble.detail)
                returned = self._recover()
                return self._report(
                    Phase.RETURN,
                    aborted=False,
                    outcome="placed",
                    reason=None,
                    detail=f"placed; the way back needed recovery: {trouble.detail}",
                    contact=contact,
                    plan=plan,
                    returned=returned,
                )
        except _PhaseFailure as stop:
            return self._stopped(stop, contact=contact, plan=plan)
        return self._report(
            Phase.RETURN,
            aborted=False,
            outcome="placed",
            reason=None,
            detail=None,
            contact=contact,
            plan=plan,
            returned=self._at_initial(),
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
        arm = plan.arm
        if arm not in self.robot.arms:
            raise ExecutionError(f"the robot has no {arm!r} arm; it has {self.robot.arms}")
        self._reset(arm=arm, abort=abort, on_phase=on_phase)
        c = self.config
        contact = False
        try:
            self._enter(Phase.PRE_POSE)
            self._pre_pose(plan.press)
            self._enter(Phase.APPROACH)
            contact = self._approach(plan.press)
            if not contact:
                raise _PhaseFailure("missed", "the palm met nothing to press on")
            self._enter(Phase.DRAG)
            q = self._q()
            T_now = self.kinematics.fk(arm, q)
            T_press = SE3.from_rotation_and_translation(
                T_now.rotation(), T_now.translation - np.array([0.0, 0.0, c.press_depth])
            )
            press = self._cartesian(T_now, T_press, q, v_max=c.approach_speed, what="press")
            self._follow(press)
            self._hold(0.1, press.q[-1])  # let the press force settle: the drag's reference
            # The drag keeps the commanded press depth (the measured TCP stays higher, held up
            # by the object: that difference is what presses).
            shift = plan.T_robot_tcp_end.translation - plan.press.T_robot_tcp_grasp.translation
            T_end = SE3.from_rotation_and_translation(
                T_press.rotation(), T_press.translation + shift
            )
            samples = []
            for _ in range(5):  # the reference: a mean, not one reading that may be a spike
                self._tick(press.q[-1])
                samples.append(self._force())
            f0 = np.mean(samples, axis=0)

            def guard() -> bool:
                df = float(np.linalg.norm(self._force() - f0))
                if df > c.drag_force:
                    self._event("contact", f"the drag stopped: wrist force changed by {df:.1f} N")
                    return True
                return False

            self._follow(
                self._cartesian(T_press, T_end, press.q[-1], v_max=c.drag_speed, what="drag"),
                guard=guard,
            )
            self._enter(Phase.RETURN)
            self._go_back()
        except _PhaseFailure as stop:
            return self._stopped(stop, contact=contact, plan=plan.press)
        return self._report(
            Phase.RETURN,
            aborted=False,
            outcome="pulled",
            reason=None,
            detail=None,
            contact=contact,
            plan=plan.press,
            returned=self._at_initial(),
        )

    # --- bookkeeping ----------------------------------------------------------------------------

    def _reset(
        self,
        *,
        arm: Arm,
        abort: Callable[[], bool] | None,
        on_phase: Callable[[Phase], None] | None,
    ) -> None:
        self._arm: Arm = arm
        self._other: Arm = "left" if arm == "right" else "right"
        self._abort = abort
        self._on_phase = on_phase
        self._events: list[ExecutionEvent] = []
        self._phase = Phase.PRE_POSE
        self._recovering = False
        self._hand_closed = False
        self._hang = 0.0
        self._hang_side = 0.0
        self._held_seen: tuple[float, float] | None = None
        self._held_local: NDArray[np.float64] | None = None
        self._t_start = self.robot.time()
        self._phase_deadline = np.inf
        self._q_initial = self.robot.arm_joint_positions(arm)
        self._has_other = self._other in self.robot.arms
        self._q_initial_other = (
            self.robot.arm_joint_positions(self._other) if self._has_other else None
        )

    def _enter(self, phase: Phase) -> None:
        self._phase = phase
        self._phase_deadline = self.robot.time() + self.config.phase_timeouts[phase]
        self._event("phase", str(phase))
        if self._on_phase is not None:
            self._on_phase(phase)

    def _event(self, kind: str, detail: str = "") -> None:
        t = self.robot.time() - self._t_start
        self._events.append(ExecutionEvent(t, self._phase, kind, detail))

    def _stopped(
        self, stop: _PhaseFailure, *, contact: bool, plan: GraspPlan | None
    ) -> ExecutionReport:
        """After an abort or a failure: recover (hand open, arm back) and report it."""
        phase = self._phase
        self._event("abort" if stop.code == "aborted" else "failure", stop.detail)
        returned = self._recover()
        return self._report(
            phase,
            aborted=stop.code == "aborted",
            outcome="aborted" if stop.code == "aborted" else "failed",
            reason=stop.code,
            detail=stop.detail,
            contact=contact,
            plan=plan,
            returned=returned,
        )

    def _report(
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
            events=tuple(self._events),
            arm=self._arm,
            detail=detail,
            contact=contact,
            T_robot_tcp_grasp=None if plan is None else plan.T_robot_tcp_grasp,
            returned=returned,
            held_reach=self._held_seen,
        )

    # --- control ticks --------------------------------------------------------------------------

    def _tick(self, q_target: NDArray[np.float64] | None = None) -> None:
        """One control tick: send the targets, let time pass, poll abort, check the timeout."""
        if q_target is not None:
            self.robot.set_arm_targets(self._arm, q_target)
        self.robot.wait(self.config.control_dt)
        abortable = not self._recovering and self._phase != Phase.RETURN
        if abortable and self._abort is not None and self._abort():
            raise _PhaseFailure("aborted", f"aborted by the operator during {self._phase}")
        if self.robot.time() > self._phase_deadline:
            raise _PhaseFailure(
                "timeout",
                f"{self._phase} took longer than {self.config.phase_timeouts[self._phase]} s",
            )

    def _path_tolerance(self) -> float:
        # Once the hand has closed on an object it may have been pushed off its planned pose:
        # small overlaps of the planned way out are tolerated then (the F/T sensor guards).
        return self.config.path_tolerance if self._hand_closed or self._recovering else 0.0

    def _force(self) -> NDArray[np.float64]:
        out: NDArray[np.float64] = np.asarray(self.robot.wrist_wrench(self._arm), float)[:3]
        return out

    def _q(self) -> NDArray[np.float64]:
        return np.asarray(self.robot.arm_joint_positions(self._arm), dtype=np.float64)

    def _q_other(self) -> NDArray[np.float64]:
        if self._other not in self.robot.arms:
            return self.kinematics.home(self._other)
        return np.asarray(self.robot.arm_joint_positions(self._other), dtype=np.float64)

    def _follow(
        self,
        traj: _Trajectory,
        *,
        guard: Callable[[], bool] | None = None,
        settle: bool = True,
    ) -> bool:
        """Stream ``traj``; ``guard`` (called every tick) returns True to stop early.

        Returns True when the guard stopped the move.
        """
        dt = self.config.control_dt
        # A long planned move may outlast the phase's timeout, which is for moves that hang.
        self._phase_deadline = max(self._phase_deadline, self.robot.time() + traj.duration + 2.0)
        t = 0.0
        while t < traj.duration:
            t += dt
            self._tick(traj.at(t))
            if guard is not None and guard():
                return True
        if settle:
            self._settle(traj.q[-1], guard=guard)
        return False

    def _settle(
        self, q_target: NDArray[np.float64], *, guard: Callable[[], bool] | None = None
    ) -> None:
        """Hold ``q_target`` until the joints are within tolerance (at most 1 s)."""
        for _ in range(round(1.0 / self.config.control_dt)):
            if np.max(np.abs(self._q() - q_target)) < self.config.joint_tolerance / 2:
                return
            self._tick(q_target)
            if guard is not None and guard():
                return

    def _hold(self, duration: float, q_target: NDArray[np.float64] | None = None) -> None:
        q = self._q() if q_target is None else q_target
        for _ in range(max(1, round(duration / self.config.control_dt))):
            self._tick(q)

    # --- planning -------------------------------------------------------------------------------

    def _plan(
        self,
        affordance: GraspAffordance,
        obstacles: SeenObstacles | None,
        target_box: BoxSpec,
    ) -> GraspPlan:
        """Plan the grasp; park the idle arm first when it would be in the way."""
        c = self.config
        if not (c.park_other_arm and self._has_other):
            return self._plan_with(affordance, obstacles, self._q_other(), raise_on_failure=True)
        q_park = self.kinematics.park(self._other)
        # Infeasible even with the idle arm out of the way: fail before anything moves.
        self._plan_with(affordance, obstacles, q_park, raise_on_failure=True)
        here = self._plan_with(affordance, obstacles, self._q_other(), raise_on_failure=False)
        in_the_way = not here.feasible or (
            can_place(
                self.kinematics,
                self._arm,
                target_box,
                q_current=self._q(),
                q_other=self._q_other(),
            )
            is not None
        )
        if not in_the_way:
            return here
        self._event("parking", f"the {self._other} arm is in the way: {here.reason or 'transport'}")
        self._move_other(q_park, "parking the idle arm")
        return self._plan_with(affordance, obstacles, self._q_other(), raise_on_failure=True)

    def _plan_with(
        self,
        affordance: GraspAffordance,
        obstacles: SeenObstacles | None,
        q_other: NDArray[np.float64],
        *,
        raise_on_failure: bool,
    ) -> GraspPlan:
        c = self.config
        q_now = self._q()
        T_tcp = tcp_pose_from_labels(affordance, self._arm)
        plan = None
        if T_tcp is not None:
            # The labelled way to take the grasp (turn, tilt), re-planned from the joints now.
            plan = plan_grasp(
                self.kinematics,
                T_tcp,
                self._arm,
                q_current=q_now,
                q_other=q_other,
                prepose_offset=c.prepose_offset,
                tilts_deg=(0.0,),
                flips=False,
                lift_height=c.lift_height,
                level=False,
            )
            if not plan.feasible:
                plan = None
        if plan is None:
            plan = plan_grasp(
                self.kinematics,
                affordance.T_robot_grasp,
                self._arm,
                q_current=q_now,
                q_other=q_other,
                prepose_offset=c.prepose_offset,
                obstacles=obstacles,
                segment=affordance.segment,
                lift_height=c.lift_height,
            )
        if raise_on_failure and not plan.feasible:
            code: FailureCode = "unreachable" if not plan.reachable else "collided"
            raise _PhaseFailure(
                code, f"cannot take the grasp with the {self._arm} arm: {plan.reason}"
            )
        return plan

    def _safe_z(self, p: NDArray[np.float64]) -> float:
        """Lowest TCP height at which the hand (and what it holds) moves freely over the
        point ``p``, m."""
        box = self.kinematics.box_under(p)
        if box is None:
            return -np.inf
        return box.top_z + self.config.safe_height + (self._hang if self._hand_closed else 0.0)

    def _held_reach(self, affordance: GraspAffordance, obstacles: SeenObstacles | None) -> float:
        """How far the object to be grasped reaches from the grasp centre, as the camera saw
        its segment, m (0 without a segmentation), capped at ``max_hang``."""
        if obstacles is None or obstacles.labels is None or affordance.segment < 0:
            return 0.0
        own = obstacles.points[obstacles.labels == affordance.segment]
        if not len(own):
            return 0.0
        reach = float(np.max(np.linalg.norm(own - affordance.position, axis=1)))
        return min(reach, self.config.max_hang)

    def _measure_held(self, affordance: GraspAffordance, obstacles: SeenObstacles | None) -> None:
        """Set how far the held object reaches below (``_hang``) and beside (``_hang_side``)
        the TCP from one camera frame taken with the object lifted (``look_after_lift``)."""
        T_tcp = self.kinematics.fk(self._arm, self._q())
        p = T_tcp.translation
        box = self.kinematics.box_under(p)
        if box is None:
            return
        frame = self.robot.capture()
        spheres = self.kinematics.body_spheres(
            {a: self.robot.arm_joint_positions(a) for a in self.robot.arms}
        )
        cloud = self_filter(
            frame.cloud_camera, frame.T_robot_camera, spheres, intrinsics=frame.intrinsics
        )
        near = held_points(frame.T_robot_camera.apply(cloud.points), p, rim_z=box.top_z)
        if near is None:
            self._event("held", "the held object is not seen clear of the rim; kept the estimate")
            return
        held = held_extent(near, p)
        self._held_seen = held
        # As the hand holds it: rigid with the TCP (its swing is what _HELD_MARGIN allows for).
        step = max(1, len(near) // _HELD_SAMPLES)
        self._held_local = T_tcp.inverse().apply(near[::step])
        down, side = held
        # What the camera saw of the object before the grasp still hangs at least as far.
        if obstacles is not None and obstacles.labels is not None and affordance.segment >= 0:
            own = obstacles.points[obstacles.labels == affordance.segment]
            if len(own):
                down = max(down, float(affordance.position[2] - own[:, 2].min()))
        self._hang = min(down + _HELD_MARGIN, self.config.max_hang)
        self._hang_side = min(side + _HELD_MARGIN, self.config.max_hang)
        self._event(
            "held", f"the held object reaches {down:.3f} m below and {side:.3f} m beside the hand"
        )

    def _ik_path(
        self,
        poses: Sequence[SE3],
        q_start: NDArray[np.float64],
        what: str,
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
        ``_path_tolerance``).
        """
        kin = self.kinematics
        qs = [q_start]
        q = q_start
        q_other = self._q_other()
        for k, T in enumerate(poses):
            seed = q
            if q_goal is not None and s is not None:
                seed = q_start + s[k] * (q_goal - q_start)
            optional = truncate_after is not None and k > truncate_after
            ik = kin.solve_ik(self._arm, T, q_seed=seed, restarts=0)
            problem = None
            if not ik.success:
                problem = f"{what}: IK fails at {T}: {ik.reason}"
            elif np.max(np.abs(ik.q - q)) > 0.5:
                problem = f"{what}: the arm would jump between IK branches at {T}"
            elif optional or k % 3 == 2 or k == len(poses) - 1:
                contacts = kin.collisions(
                    self._arm,
                    ik.q,
                    q_other=q_other,
                    hand_closed=self._hand_closed,
                    tolerance=self._path_tolerance() if tolerance is None else tolerance,
                )
                if contacts:
                    problem = f"{what}: the path collides: {contacts[0]}"
            if problem is not None:
                if optional:
                    break
                raise _PhaseFailure("unreachable", problem)
            q = ik.q
            qs.append(q)
        return np.asarray(qs)

    def _goal_ik(self, T: SE3, q_seed: NDArray[np.float64], what: str) -> NDArray[np.float64]:
        """A collision-free IK solution for ``T``, nearest ``q_seed``."""
        ik = self.kinematics.solve_ik(
            self._arm, T, q_seed=q_seed, avoid_collisions=True, q_other=self._q_other()
        )
        if not ik.success:
            raise _PhaseFailure("unreachable", f"{what}: {ik.reason}")
        if ik.contacts:
            raise _PhaseFailure("unreachable", f"{what}: every solution collides: {ik.contacts[0]}")
        return ik.q

    def _timing(
        self,
        tcp_positions: NDArray[np.float64],
        rotation: float,
        q_path: NDArray[np.float64],
        v_max: float,
    ) -> float:
        """Duration, s, of a minimum-jerk move along a path within the speed limits."""
        c = self.config
        length = float(np.sum(np.linalg.norm(np.diff(tcp_positions, axis=0), axis=1)))
        joint = float(np.max(np.sum(np.abs(np.diff(q_path, axis=0)), axis=0)))
        mean = max(length / v_max, rotation / c.max_tcp_rotation_speed, joint / c.max_joint_speed)
        return max(_MIN_JERK_PEAK * mean, 0.3)

    def _cartesian(
        self,
        T_from: SE3,
        T_to: SE3,
        q_start: NDArray[np.float64],
        *,
        v_max: float,
        what: str,
        q_goal: NDArray[np.float64] | None = None,
        step: float = 0.01,
    ) -> _Trajectory:
        """A straight-line, slerped TCP move as a minimum-jerk joint trajectory; ``q_goal``
        (default: solved here) is the joint solution it should end in."""
        p0, p1 = T_from.translation, T_to.translation
        angle = rotation_angle(T_from.rotation(), T_to.rotation())
        n = max(2, int(np.ceil(max(float(np.linalg.norm(p1 - p0)) / step, angle / 0.05))) + 1)
        s = np.linspace(0.0, 1.0, n)
        poses = _interpolate(T_from, T_to, s[1:])
        if q_goal is None:
            q_goal = self._goal_ik(T_to, q_start, what)
        q_path = self._ik_path(poses, q_start, what, q_goal=q_goal, s=s[1:])
        tcp = np.array([p0 + si * (p1 - p0) for si in s])
        duration = self._timing(tcp, angle, q_path, v_max)
        return _Trajectory(duration * _inverse_min_jerk(s), q_path)

    def _joint_move(
        self, q_from: NDArray[np.float64], q_to: NDArray[np.float64], what: str
    ) -> _Trajectory:
        """A collision-free joint-space move (straight, or around obstacles by RRT-connect),
        minimum-jerk along the path, TCP and joint speeds capped."""
        return self._joint_move_through([q_from, q_to], what)

    # --- phases ---------------------------------------------------------------------------------

    def _collision_guard(self, what: str) -> Callable[[], bool]:
        f0 = self._force()
        limit = self.config.collision_force

        def guard() -> bool:
            df = float(np.linalg.norm(self._force() - f0))
            if df > limit:
                raise _PhaseFailure("collided", f"{what}: wrist force changed by {df:.1f} N")
            return False

        return guard

    def _pre_pose(self, plan: GraspPlan) -> None:
        """Joint-space to a pose above the pre-pose (at the safe height over the box if that
        pose is free, else lower), then straight down to the pre-pose."""
        c = self.config
        kin = self.kinematics
        T_pre = plan.T_robot_tcp_prepose
        p_pre = T_pre.translation
        z_safe = max(p_pre[2], self._safe_z(p_pre))
        q_other = self._q_other()
        T_above, q_above = T_pre, plan.q_prepose
        why: str | None = None
        for z in (z_safe, (z_safe + p_pre[2]) / 2, p_pre[2]):
            T = SE3.from_rotation_and_translation(T_pre.rotation(), [p_pre[0], p_pre[1], z])
            ik = kin.solve_ik(
                self._arm, T, q_seed=plan.q_prepose, avoid_collisions=True, q_other=q_other
            )
            if ik.success and not ik.contacts:
                T_above, q_above = T, ik.q
                break
            why = ik.reason if not ik.success else f"it collides: {ik.contacts[0]}"
        else:
            raise _PhaseFailure("unreachable", f"no pose above the pre-pose: {why}")
        self._follow(
            self._joint_move(self._q(), q_above, "move above the grasp"),
            guard=self._collision_guard("moving to the pre-pose"),
        )
        if T_above.translation[2] > p_pre[2] + 1e-3:
            # From the planned pose, not the measured one: servo errors would tilt the path.
            traj = self._cartesian(
                T_above,
                T_pre,
                self._q(),
                v_max=c.max_tcp_speed / 2,
                what="descent to the pre-pose",
                q_goal=plan.q_prepose,
            )
            self._follow(traj, guard=self._collision_guard("descending to the pre-pose"))

    def _approach(self, plan: GraspPlan, *, close_height: float | None = None) -> bool:
        """Guarded move towards the grasp; True when it stopped on contact. A grasp lower
        than ``close_height`` over the floor ends with the TCP that high (see
        ``ExecutorConfig.close_height``); None for a palm that must press (pulls)."""
        c = self.config
        kin = self.kinematics
        self._hold(0.15)  # let the arm come to rest: a clean force reading to compare with
        samples = []
        for _ in range(5):
            self._tick(None)
            samples.append(self._force())
        f0 = np.mean(samples, axis=0)
        T_start = kin.fk(self._arm, self._q())
        p_start = T_start.translation
        p_grasp = plan.T_robot_tcp_grasp.translation
        direction = p_grasp - p_start
        length = float(np.linalg.norm(direction))
        if length < 1e-6:
            return False
        direction /= length
        end = length + c.approach_overshoot
        box = self.kinematics.box_under(p_grasp)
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
        q_start = self._q()
        # Seeds on the joint line through a grasp solution on the arm's present branch,
        # extrapolated past it.
        ik = self.kinematics.solve_ik(self._arm, plan.T_robot_tcp_grasp, q_seed=q_start, restarts=0)
        q_grasp = ik.q if ik.success else plan.q_grasp
        q_end_hint = q_start + (q_grasp - q_start) * (end / length)
        # The overshoot past the grasp centre is cut where the arm would touch a known box.
        last_needed = int(np.searchsorted(s * end, length - 1e-9))
        # The approach is slow and guarded by the wrist sensor, which stops it on any contact:
        # a path re-solved from the arm's present pose may overlap a box a little more than
        # the labelled grasp did (``path_tolerance``); a low grasp's fingertips meet the floor.
        q_path = self._ik_path(
            _interpolate(T_start, T_end, s[1:]),
            q_start,
            "approach",
            q_goal=q_end_hint,
            s=s[1:],
            truncate_after=last_needed - 1,
            tolerance=c.path_tolerance,
        )
        times = _constant_speed_times(s[: len(q_path)] * end, c.approach_speed, ramp=0.15)
        contact = {"hit": False}

        def guard() -> bool:
            df = float(np.linalg.norm(self._force() - f0))
            if df > c.contact_force:
                contact["hit"] = True
                self._event("contact", f"wrist force changed by {df:.1f} N")
                return True
            return False

        self._follow(_Trajectory(times, q_path), guard=guard)
        if contact["hit"]:
            self._hold(0.1)  # stop where the contact was felt: hold the measured joints
        else:
            self._event("contact", "no contact felt: reached the end of the approach")
        return bool(contact["hit"])

    def _close(self) -> None:
        c = self.config
        arm = self._arm
        q = self._q()
        ramp = max(1, round(c.close_time / c.control_dt))
        for k in range(1, ramp + 1):
            self.robot.set_hand(arm, k / ramp)
            self._tick(q)
        window = max(1, round(0.1 / c.control_dt))
        last = self.robot.hand_closure(arm)
        while True:
            for _ in range(window):
                self._tick(q)
            now = self.robot.hand_closure(arm)
            if abs(now - last) < c.close_still:
                break
            last = now
        self._event("closed", f"closure {now:.3f}")

    def _lift(self) -> None:
        """Straight up by ``lift_height`` (at least to the safe height over the box); where the
        arm would meet something known (the other arm) above the safe height, it stops there."""
        c = self.config
        q_start = self._q()
        T_now = self.kinematics.fk(self._arm, q_start)
        p = T_now.translation
        z_safe = self._safe_z(p)
        z = max(p[2] + c.lift_height, z_safe)
        T_up = SE3.from_rotation_and_translation(T_now.rotation(), [p[0], p[1], z])
        n = max(2, int(np.ceil((z - p[2]) / 0.01)) + 1)
        s = np.linspace(0.0, 1.0, n)
        # The hand itself must clear the rim; the extra height for what it holds is taken as
        # far as the arm reaches (the transport's via-point goes higher still).
        z_needed = z_safe - self._hang
        needed = int(np.searchsorted(p[2] + s * (z - p[2]), z_needed - 1e-9))
        q_path = self._ik_path(
            _interpolate(T_now, T_up, s[1:]), q_start, "lift", truncate_after=needed - 1
        )
        if len(q_path) < 2:
            return  # above the safe height already and blocked right away: transport from here
        s = s[: len(q_path)]
        tcp = p[None] + (s * (z - p[2]))[:, None] * np.array([0.0, 0.0, 1.0])
        duration = self._timing(tcp, 0.0, q_path, c.lift_speed)
        # Guarded once the object hangs from the hand (its weight taken, the press on the pile
        # released): a lift that pulls what it holds against something (the other hand, a wall,
        # a neighbour it is caught on) stops instead of tearing on.
        armed: dict[str, Callable[[], bool]] = {}
        t_arm = self.robot.time() + _LIFT_GUARD_DELAY * duration

        def guard() -> bool:
            if "collision" not in armed:
                if self.robot.time() < t_arm:
                    return False
                armed["collision"] = self._collision_guard("lift")
            return armed["collision"]()

        self._follow(_Trajectory(duration * _inverse_min_jerk(s / s[-1]), q_path), guard=guard)

    def _place_pose(
        self, target_box: BoxSpec, R_now: NDArray[np.float64], q_now: NDArray[np.float64]
    ) -> tuple[SE3, NDArray[np.float64]]:
        """A reachable, collision-free TCP pose above the target box (see find_place_pose)."""
        found = find_place_pose(
            self.kinematics,
            self._arm,
            target_box,
            R_robot_tcp=R_now,
            q_seed=q_now,
            q_other=self._q_other(),
            hang=self._hang,
        )
        if found is None:
            raise _PhaseFailure(
                "unreachable", f"no reachable pose above the target box for the {self._arm} arm"
            )
        return found

    def _transport(self, target_box: BoxSpec) -> None:
        """VMP from the lift to above the target box, through a via-point over the rims; if
        that path would hit something known (the other arm), a collision-free joint path."""
        c = self.config
        arm = self._arm
        q_now = self._q()
        T_now = self.kinematics.fk(arm, q_now)
        T_place, q_place = self._place_pose(target_box, T_now.rotation(), q_now)
        traj = None
        reason = ""
        # The via-point clears the rims by the held object's reach if the arm gets there, else
        # by as much of it as it can; the joint path, blind to what the hand holds, is last.
        for share in (1.0, 0.5, 0.0):
            try:
                traj = self._vmp_transport(T_now, T_place, q_now, hang=share * self._hang)
                break
            except _PhaseFailure as failure:
                reason = failure.detail
            if self._hang == 0.0:
                break
        trajs = [traj] if traj is not None else []
        if traj is None:
            self._event("replanned", f"VMP path unusable ({reason}); joint path instead")
            trajs = self._held_joint_transport(q_now, T_now, T_place, q_place, target_box)
        collision = self._collision_guard("transport")

        def guard() -> bool:
            closure = self.robot.hand_closure(arm)
            if closure >= c.empty_closure:
                self._event("hand_empty", f"closure {closure:.3f} during transport")
                raise _PhaseFailure(
                    "dropped", f"the hand became empty during transport ({closure:.3f})"
                )
            return collision()

        for part in trajs:
            self._follow(part, guard=guard)

    def _held_clash(self, q_path: NDArray[np.float64]) -> str | None:
        """Where a joint path would sweep the held object into a known box's wall: the object
        reaches up to ``_hang`` from the TCP (below it, or sideways as it swings), so within
        that distance of a wall (horizontally) the TCP must be that much above the rim. The
        joint planner's collision model knows the hand, not what it holds. None when clear."""
        if not self._hand_closed or self._hang <= 0.0:
            return None
        if self._held_local is not None:
            return self._held_points_clash(q_path)
        reach = self._hang_side + self.kinematics.config.wall + _HELD_MARGIN
        for q in q_path:
            p = self.kinematics.fk(self._arm, q).translation
            for name, box in self.kinematics.boxes.items():
                near_wall = abs(float(box.wall_distance(p[None])[0])) < reach
                if near_wall and p[2] - self._hang < box.top_z + _HELD_MARGIN:
                    return (
                        f"the held object (reach {self._hang:.2f} m) would meet the {name} "
                        f"box's wall with the TCP at {np.round(p, 3).tolist()}"
                    )
        return None

    def _held_points_clash(self, q_path: NDArray[np.float64]) -> str | None:
        """``_held_clash`` for an object the camera measured in the hand: its points, carried
        rigidly with the TCP along the path, must keep ``_HELD_MARGIN`` from every wall."""
        assert self._held_local is not None
        wall = self.kinematics.config.wall
        for q in q_path:
            T = self.kinematics.fk(self._arm, q)
            pts = T.apply(self._held_local)
            for name, box in self.kinematics.boxes.items():
                hit = wall_crossing(box, pts, wall=wall, margin=_HELD_MARGIN)
                if hit.any():
                    p = np.round(pts[hit][0], 3).tolist()
                    return (
                        f"the held object would meet the {name} box's wall at {p} with the "
                        f"TCP at {np.round(T.translation, 3).tolist()}"
                    )
        return None

    def _held_joint_transport(
        self,
        q_now: NDArray[np.float64],
        T_now: SE3,
        T_place: SE3,
        q_place: NDArray[np.float64],
        target_box: BoxSpec,
    ) -> list[_Trajectory]:
        """The transport when no VMP path is reachable: a joint-space move to a pose above the
        release pose high enough for the held object to clear the target box's rim (directly,
        else through a pose over the rims between the boxes), then straight down to the
        release pose. Every joint path is checked against the held object's reach
        (``_held_clash``); none clear: "unreachable" (the hand opens where it is, over the box
        it lifted from) rather than dragging the object over a wall."""
        c = self.config
        p_place = T_place.translation
        z_clear = target_box.top_z + self._hang + 2 * _HELD_MARGIN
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
                    else self._goal_ik(T_high, q_place, "transport")
                )
            except _PhaseFailure as failure:
                why = failure.detail
                continue
            rims = max(b.top_z for b in self.kinematics.boxes.values())
            p0 = T_now.translation
            z_via = rims + self._hang + 2 * _HELD_MARGIN + c.via_clearance
            T_via = SE3.from_rotation_and_translation(
                T_place.rotation(), [(p0[0] + p_place[0]) / 2, (p0[1] + p_place[1]) / 2, z_via]
            )
            for via in (None, T_via):
                try:
                    stops = [q_now, q_high]
                    if via is not None:
                        stops.insert(1, self._goal_ik(via, (q_now + q_high) / 2, "transport"))
                    traj = self._joint_move_through(stops, "transport")
                except _PhaseFailure as failure:
                    why = failure.detail
                    continue
                clash = self._held_clash(traj.q)
                if clash is not None:
                    why = clash
                    continue
                if q_high is q_place:
                    return [traj]
                down = self._cartesian(
                    T_high,
                    T_place,
                    traj.q[-1],
                    v_max=c.max_tcp_speed / 2,
                    what="lowering into the target box",
                    q_goal=q_place,
                )
                return [traj, down]
        raise _PhaseFailure("unreachable", f"transport: {why}")

    def _joint_move_through(self, stops: Sequence[NDArray[np.float64]], what: str) -> _Trajectory:
        """One minimum-jerk joint trajectory through collision-free joint paths (straight, or
        around obstacles by RRT-connect) between consecutive ``stops``, TCP and joint speeds
        capped."""
        legs: list[NDArray[np.float64]] = []
        for q_from, q_to in itertools.pairwise(stops):
            waypoints = self.kinematics.plan_joint_path(
                self._arm,
                q_from,
                q_to,
                q_other=self._q_other(),
                hand_closed=self._hand_closed,
                tolerance=self._path_tolerance(),
                clearance=self.config.motion_clearance,
            )
            if waypoints is None:
                raise _PhaseFailure("unreachable", f"{what}: no collision-free joint path")
            legs.append(waypoints if not legs else waypoints[1:])
        q, s, _ = _resample_joint_path(np.concatenate(legs))
        tcp = np.array([self.kinematics.fk(self._arm, qk).translation for qk in q])
        R0 = self.kinematics.fk(self._arm, q[0]).rotation()
        R1 = self.kinematics.fk(self._arm, q[-1]).rotation()
        duration = self._timing(tcp, rotation_angle(R0, R1), q, self.config.max_tcp_speed)
        return _Trajectory(duration * _inverse_min_jerk(s), q)

    def _vmp_transport(
        self, T_now: SE3, T_place: SE3, q_now: NDArray[np.float64], *, hang: float
    ) -> _Trajectory:
        c = self.config
        p0, p1 = T_now.translation, T_place.translation
        rims = [b.top_z + c.safe_height + hang for b in self.kinematics.boxes.values()]
        z_via = max([p0[2], p1[2], *rims]) + c.via_clearance
        via = np.array([(p0[0] + p1[0]) / 2, (p0[1] + p1[1]) / 2, z_via])
        n = max(20, int(np.ceil(np.linalg.norm(p1 - p0) / 0.01)))
        x = np.linspace(1.0, 0.0, n + 1)
        positions = self.vmp.at(x, start=p0, goal=p1, via_points=[(0.5, via)])
        s = _min_jerk(1.0 - x)
        rotations = _slerp(T_now.rotation(), T_place.rotation(), s)
        poses = [
            SE3.from_rotation_and_translation(R, pos)
            for R, pos in zip(rotations[1:], positions[1:], strict=True)
        ]
        q_path = self._ik_path(poses, q_now, "transport")
        # Phase runs linearly in time (x = 1 - t / T); T keeps every speed within its limit.
        dx = 1.0 / n
        v = np.max(np.linalg.norm(np.diff(positions, axis=0), axis=1)) / dx
        w = max(
            rotation_angle(rotations[k], rotations[k + 1]) / dx for k in range(len(rotations) - 1)
        )
        qd = float(np.max(np.abs(np.diff(q_path, axis=0)))) / dx
        duration = max(v / c.max_tcp_speed, w / c.max_tcp_rotation_speed, qd / c.max_joint_speed)
        return _Trajectory(max(duration, 1.0) * (1.0 - x), q_path)

    def _release(self) -> None:
        c = self.config
        q = self._q()
        ramp = max(1, round(c.release_time / c.control_dt))
        start = self.robot.hand_closure(self._arm)
        for k in range(1, ramp + 1):
            self.robot.set_hand(self._arm, start * (1 - k / ramp))
            self._tick(q)
        self.robot.set_hand(self._arm, 0.0)
        self._hold(c.release_time, q)
        self._hand_closed = False
        self._event("released")

    def _move_other(self, q_to: NDArray[np.float64], what: str) -> None:
        """Move the idle arm along a collision-free joint path; the working arm holds still."""
        if not self._has_other:
            return
        other = self._other
        q_from = np.asarray(self.robot.arm_joint_positions(other), dtype=np.float64)
        if np.max(np.abs(q_to - q_from)) < self.config.joint_tolerance:
            return
        q_hold = self._q()
        waypoints = self.kinematics.plan_joint_path(
            other, q_from, q_to, q_other=q_hold, clearance=self.config.motion_clearance
        )
        if waypoints is None:
            raise _PhaseFailure("unreachable", f"{what}: no collision-free joint path")
        q, s, length = _resample_joint_path(waypoints)
        duration = max(0.5, _MIN_JERK_PEAK * length / self.config.idle_joint_speed)
        traj = _Trajectory(duration * _inverse_min_jerk(s), q)
        self._phase_deadline = max(self._phase_deadline, self.robot.time() + duration + 2.0)
        t = 0.0
        dt = self.config.control_dt
        while t < duration + 0.3:
            t += dt
            self.robot.set_arm_targets(other, traj.at(t))
            self._tick(q_hold)

    def _go_back(self) -> None:
        """Straight up out of any box, then joint-space back to the initial joint positions."""
        c = self.config
        kin = self.kinematics
        q = self._q()
        T_now = kin.fk(self._arm, q)
        p = T_now.translation
        z_safe = self._safe_z(p)
        if p[2] < z_safe - 1e-3:
            T_up = SE3.from_rotation_and_translation(T_now.rotation(), [p[0], p[1], z_safe])
            try:
                self._follow(self._cartesian(T_now, T_up, q, v_max=c.lift_speed, what="retreat"))
            except _PhaseFailure:
                if not self._recovering:
                    raise
        try:
            self._follow(self._joint_move(self._q(), self._q_initial, "return"))
        except _PhaseFailure:
            if not self._recovering:
                raise
            # Last resort on the way back: the direct joint move, unchecked.
            q_from = self._q()
            n = max(2, int(np.ceil(np.max(np.abs(self._q_initial - q_from)) / 0.03)) + 1)
            s = np.linspace(0.0, 1.0, n)
            q_path = q_from[None] + s[:, None] * (self._q_initial - q_from)[None]
            duration = max(0.5, _MIN_JERK_PEAK * float(np.max(np.abs(q_path[-1] - q_path[0]))))
            self._follow(_Trajectory(duration * _inverse_min_jerk(s), q_path))
        if self._q_initial_other is not None and self.config.park_other_arm:
            try:
                self._move_other(self._q_initial_other, "bringing the idle arm back")
            except _PhaseFailure:
                if not self._recovering:
                    raise
        self._event("returned", f"joint error {self._joint_error():.4f} rad")

    def _recover(self) -> bool:
        """Open the hand, get out of the box, return to the initial pose; True when back."""
        self._recovering = True
        self._enter(Phase.RECOVER)
        try:
            self.robot.set_hand(self._arm, 0.0)
            self._hold(self.config.release_time)  # stop where it is while the fingers open
            self._hand_closed = False
            self._go_back()
        except _PhaseFailure as stop:
            self._event("failure", f"recovery: {stop.detail}")
        return self._at_initial()

    def _joint_error(self) -> float:
        return float(np.max(np.abs(self._q() - self._q_initial)))

    def _at_initial(self) -> bool:
        return self._joint_error() < self.config.joint_tolerance


# --- path helpers ----------------------------------------------------------------------------


def _interpolate(T_from: SE3, T_to: SE3, s: NDArray[np.float64]) -> list[SE3]:
    """Poses at path parameters s in [0, 1]: linear in position, slerp in rotation."""
    rotations = _slerp(T_from.rotation(), T_to.rotation(), s)
    p0, p1 = T_from.translation, T_to.translation
    return [
        SE3.from_rotation_and_translation(R, p0 + si * (p1 - p0))
        for R, si in zip(rotations, s, strict=True)
    ]


def _slerp(
    R_from: NDArray[np.float64], R_to: NDArray[np.float64], s: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(len(s), 3, 3) rotations slerped from ``R_from`` (s = 0) to ``R_to`` (s = 1)."""
    key = Rotation.from_matrix(np.stack([R_from, R_to]))
    out: NDArray[np.float64] = Slerp([0.0, 1.0], key)(np.clip(s, 0.0, 1.0)).as_matrix()
    return out


def _inverse_min_jerk(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Normalised times (in [0, 1]) at which a minimum-jerk profile reaches path values s."""
    grid = np.linspace(0.0, 1.0, 2001)
    out: NDArray[np.float64] = np.interp(s, _min_jerk(grid), grid)
    out[0], out[-1] = 0.0, 1.0
    return out


def _constant_speed_times(
    distance: NDArray[np.float64], speed: float, *, ramp: float
) -> NDArray[np.float64]:
    """Times, s, at which a move reaches each distance (m) at ``speed`` with linear
    acceleration and deceleration ramps of ``ramp`` s (a trapezoidal profile)."""
    total = float(distance[-1])
    d_ramp = 0.5 * speed * ramp
    if total <= 2 * d_ramp:  # too short to reach full speed: a triangle
        ramp = float(np.sqrt(total / speed * ramp))
        d_ramp = total / 2
        speed = 2 * d_ramp / ramp
    accel = speed / ramp
    t_cruise = (total - 2 * d_ramp) / speed
    out = np.empty_like(distance)
    for k, d in enumerate(distance):
        if d <= d_ramp:
            out[k] = np.sqrt(2 * d / accel)
        elif d <= total - d_ramp:
            out[k] = ramp + (d - d_ramp) / speed
        else:
            rest = max(total - d, 0.0)
            out[k] = 2 * ramp + t_cruise - np.sqrt(2 * rest / accel)
    # Strictly increasing for interpolation.
    return np.maximum.accumulate(out + np.arange(len(out)) * 1e-9)
