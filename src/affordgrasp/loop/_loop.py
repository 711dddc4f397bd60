"""The robot loop against the ``Robot`` protocol: look, label, decide, act, one step at a time.

Everything here uses only what a real robot has (camera frames, joint states and odometry,
the wrist F/T sensors, the known boxes); a real ARMAR-6 driver runs the same loop with no
simulator. Who decides is the :class:`~affordgrasp.loop.Operator` in the manual and
semi-autonomous modes, the selection policy in the autonomous one. What drives the loop (an
experiment with its referee and cancel rules, a console) calls :meth:`RobotLoop.look`, then
:meth:`RobotLoop.decide`, then :meth:`RobotLoop.act` with what was decided.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances import (
    GraspAffordance,
    PullAffordance,
    PullConfig,
    manual_affordance,
    pull_affordances,
)
from affordgrasp.errors import InputError
from affordgrasp.execution._stance import DEFAULT_STANCES, Stance
from affordgrasp.geometry import BoxSpec
from affordgrasp.io import PointCloud, SceneSpec
from affordgrasp.loop._operator import (
    Choose,
    Clear,
    Decision,
    DrawLine,
    LoopEvent,
    Mode,
    Offer,
    Operator,
    PolicyOperator,
    PullOffer,
    Stop,
    SwitchMode,
    check_mode,
)
from affordgrasp.perception import Segmentation, self_filter
from affordgrasp.pipeline import Pipeline, PipelineConfig
from affordgrasp.robot import Arm, Robot
from affordgrasp.selection import (
    FailureMemory,
    SelectionContext,
    SelectionPolicy,
    get_policy,
    is_executable,
    only_flat_parts,
)

if TYPE_CHECKING:
    from affordgrasp.execution import ArmKinematics, ExecutorConfig, GraspExecutor, PullPlan
    from affordgrasp.execution._seen import SeenObstacles
    from affordgrasp.execution._stance import StanceModels


@dataclass(frozen=True, kw_only=True)
class LoopConfig:
    """How the robot looks and what it may do beyond the paper.

    Attributes:
        frames_per_look: Camera frames the temporal filter sees before each decision.
        frame_interval_s: Robot time between two frames of a look, s.
        pipeline: Perception and affordance settings.
        max_pulls: Beyond the paper: pulls of an object lying against a wall away from it
            (``PullAffordance``), at most this many per run; the autonomous mode pulls when no
            grasp is left, and the manual and semi-autonomous modes offer the next pull to the
            operator (``Offer.pulls``). 0 keeps the paper's protocol. Pulls are not grasp
            executions.
        pull: Which objects get pulls and how far.
        label_all: Label every affordance of an autonomous look (what an operator's view
            shows). False labels lazily when the policy can rank (``SelectionPolicy``): in its
            order until one is executable; the rest stay unlabelled. The semi-autonomous mode
            always labels all; the manual mode labels none.
        mobile: Beyond the paper: the platform drives. When no grasp is executable from where
            it stands, the candidates are labelled from each of ``stances`` in turn; the first
            executable one is taken from there (the platform drives to it, and back after).
        stances: Stances to try, odometry frame (the start stance first).
    """

    frames_per_look: int = 10
    frame_interval_s: float = 0.05
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    max_pulls: int = 12
    pull: PullConfig = field(default_factory=PullConfig)
    label_all: bool = False
    mobile: bool = False
    stances: tuple[Stance, ...] = DEFAULT_STANCES

    def __post_init__(self) -> None:
        if self.frames_per_look < 1:
            raise InputError(f"frames_per_look must be >= 1, got {self.frames_per_look}")
        if self.frame_interval_s < 0:
            raise InputError(f"frame_interval_s must be >= 0, got {self.frame_interval_s}")
        if self.max_pulls < 0:
            raise InputError(f"max_pulls must be >= 0, got {self.max_pulls}")


# --- what the loop decided ------------------------------------------------------------------


@dataclass(frozen=True)
class GraspAction:
    """Execute ``affordance`` with ``arm`` (in the robot frame); ``by`` says who chose it:
    "policy", "operator" (an id) or "line" (a manual line, no feasibility check)."""

    affordance: GraspAffordance
    arm: Arm
    mode: Mode
    by: str
    stance: _StanceGrasp | None = None


@dataclass(frozen=True)
class PullAction:
    """Pull an object away from a wall (autonomous mode, when no grasp is left)."""

    pull: PullAffordance
    plan: PullPlan


@dataclass(frozen=True)
class NoAction:
    """Nothing moves this step: a clear, a mode switch or a refused decision (``why``)."""

    why: str
    refused: bool = False


@dataclass(frozen=True)
class Finish:
    """The loop ends: the operator stopped, or nothing is possible (``reason``); ``pull_note``
    says why no pull followed when no grasp was left."""

    reason: str
    pull_note: str | None = None


Action = GraspAction | PullAction | NoAction | Finish


@dataclass(frozen=True)
class GraspOutcome:
    """What the robot knows of one grasp execution (no referee).

    Attributes:
        action: What was executed.
        outcome: The robot's own account: "placed", "failed" or "aborted".
        reason: Failure code, None when placed.
        detail: What its sensors told it, or None.
        phase_reached: The last phase entered.
        duration_s: Robot time it took, s (driving to and from a stance included).
        held_reach: How far what the hand held reached, m, or None.
        labels: The labels it was executed with (``to_dict``), in the platform's frame of
            its stance; None when executed unlabelled (a manual line).
    """

    action: GraspAction
    outcome: str
    reason: str | None
    detail: str | None
    phase_reached: str
    duration_s: float
    held_reach: tuple[float, float] | None
    labels: dict[str, object] | None


# Only flat parts beyond the hand are in view: no grasp or pull will take them.
ONLY_FLAT_PARTS = "only flat parts beyond the hand are left"
NO_REACHABLE = "no reachable affordance"
# How often the operator is asked again on one look after a refused decision.
ASKS_PER_LOOK = 3

# A pull repeats an earlier one when its contact lies this close to the earlier contact, m: an
# object a pull moved further than this gets another pull from where it is now.
REPEATED_PULL = 0.02


def over_box(spheres: NDArray[np.float64], box: BoxSpec, above_rim: float) -> NDArray[np.float64]:
    """The spheres (K, 4) that reach into ``box``'s inner volume or up to ``above_rim`` m above
    its rim: the only part of a frame the pipeline keeps."""
    local = box.to_box_frame(spheres[:, :3])
    half = np.asarray(box.size) / 2
    r = spheres[:, 3]
    keep = (np.abs(local[:, 0]) <= half[0] + r) & (np.abs(local[:, 1]) <= half[1] + r)
    keep &= (local[:, 2] >= -half[2] - r) & (local[:, 2] <= half[2] + above_rim + r)
    return spheres[keep]


def repeats(pull: PullAffordance, done: dict[str, object]) -> bool:
    """Whether ``pull`` would do again the earlier pull ``done`` (its record)."""
    contact = np.asarray(done["contact"], dtype=np.float64)
    direction = np.asarray(done["direction"], dtype=np.float64)
    return (
        done.get("tool", "palm") == pull.tool
        and float(direction @ pull.direction) > 0.9
        and float(np.linalg.norm(contact - pull.contact)) < REPEATED_PULL
    )


def next_pull(
    seg: Segmentation,
    box: BoxSpec,
    kinematics: ArmKinematics,
    robot: Robot,
    done: Sequence[dict[str, object]],
    config: PullConfig,
) -> tuple[PullAffordance, PullPlan] | None:
    """The first pull (nearest its wall first) that an arm can do and that does not repeat an
    earlier one: the same tool, the same way, its contact within ``REPEATED_PULL`` of the
    earlier contact (the object did not move, so the same pull would do the same)."""
    from affordgrasp.execution import plan_pull

    for pull in pull_affordances(seg, box, config=config):
        if any(repeats(pull, d) for d in done):
            continue
        for arm in robot.arms:
            plan = plan_pull(kinematics, pull, arm, q_current=robot.arm_joint_positions(arm))
            if plan is not None:
                return pull, plan
    return None


@dataclass(frozen=True)
class _StanceGrasp:
    """A grasp labelled from another stance: the affordance in the odometry frame, the same
    in that platform's frame with its labels, the stance, its self-model and the executor's
    settings."""

    affordance: GraspAffordance
    in_base: GraspAffordance
    stance: Stance
    kinematics: ArmKinematics
    config: ExecutorConfig


def grasp_from_another_stance(
    candidates: Sequence[GraspAffordance],
    stances: Sequence[Stance],
    models: StanceModels,
    robot: Robot,
    home_executor: GraspExecutor,
    boxes: dict[str, BoxSpec],
    seg: Segmentation | None,
    lazy: bool,
) -> _StanceGrasp | None:
    """The first executable candidate (in the given order) from the first stance after the
    start one that has any: labelled with that stance's self-model, the known boxes and seen
    points as the platform would see them from there."""
    from affordgrasp.execution import label_affordances
    from affordgrasp.execution._seen import SeenObstacles
    from affordgrasp.execution._stance import boxes_seen_from

    if not candidates:
        return None
    q_now = {arm: robot.arm_joint_positions(arm) for arm in robot.arms}
    config = home_executor.config
    for stance in stances:
        if stance == Stance(0.0, 0.0):
            continue
        T_base_odom = stance.T_odom_base().inverse()
        kin = models(stance)
        seen = boxes_seen_from(boxes, stance.T_odom_base())
        obstacles = (
            None if seg is None else SeenObstacles(T_base_odom.apply(seg.cloud.points), seg.labels)
        )
        moved = [a.with_(T_robot_grasp=T_base_odom @ a.T_robot_grasp) for a in candidates]
        done = label_affordances(
            moved,
            kin,
            q_current=q_now,
            prepose_offset=config.prepose_offset,
            obstacles=obstacles,
            target_box=seen["target"],
            lift_height=config.lift_height,
            park_other=config.park_other_arm,
            until=is_executable if lazy else None,
        )
        for original, a in zip(candidates, done, strict=True):
            if a.labels is not None and a.labels.feasible:
                return _StanceGrasp(original, a, stance, kin, config)
    return None


def nearer_arm(robot: Robot, affordance: GraspAffordance) -> Arm:
    """The arm on the affordance's side of the robot (left for y >= 0), or the only one."""
    side: Arm = "left" if float(affordance.position[1]) >= 0 else "right"
    return side if side in robot.arms else robot.arms[0]


@dataclass
class _LookState:
    """What the latest look left for the autonomous fallbacks and the account of what is left."""

    offer: Offer
    todo: list[GraspAffordance]
    lazy: bool
    context: SelectionContext
    obstacles: SeenObstacles | None
    labelled: list[GraspAffordance]
    pull: tuple[PullAffordance, PullPlan] | None = None  # the offered pull and its plan


class RobotLoop:
    """Look, label, decide, act on one robot, in one of the three modes.

    Args:
        robot: The robot (simulated or real).
        kinematics: Its self-model with the known boxes.
        boxes: The known boxes, robot frame: "source" (where the objects are) and "target".
        operator: Who decides in the manual and semi-autonomous modes and may abort in any;
            the default never does (a fully autonomous run).
        mode: The mode of the first decision.
        policy: The selection policy of the autonomous mode (``policy_names()``).
        config: How to look, and the autonomous mode's pulls and stances.
        seed: Seeds the perception's random choices.
        executor: The executor to use (default: a ``GraspExecutor`` with its defaults).

    Attributes:
        mode: The mode now.
        events: The operator's log: choices, lines, clears, switches, stops, aborts, refusals,
            executions and pulls, with their times.
        memory: Failed grasps of this run, followed as the objects move.
        pulls: The pulls made (their records).
        last: The latest look's labelled affordances, segmentation and policy context.
    """

    def __init__(
        self,
        robot: Robot,
        kinematics: ArmKinematics,
        boxes: dict[str, BoxSpec],
        *,
        operator: Operator | None = None,
        mode: str = "autonomous",
        policy: str = "clearance",
        config: LoopConfig | None = None,
        seed: int = 0,
        executor: GraspExecutor | None = None,
    ) -> None:
        from affordgrasp.execution import GraspExecutor
        from affordgrasp.execution._stance import StanceModels

        if "source" not in boxes or "target" not in boxes:
            raise InputError(f"the loop needs a 'source' and a 'target' box, got {list(boxes)}")
        self.robot = robot
        self.kinematics = kinematics
        self.boxes = dict(boxes)
        self.operator: Operator = operator if operator is not None else PolicyOperator()
        self.mode: Mode = check_mode(mode)
        self.policy_name = policy
        self.policy: SelectionPolicy = get_policy(policy)
        self.config = config if config is not None else LoopConfig()
        self.seed = seed
        self.executor = executor if executor is not None else GraspExecutor(robot, kinematics)
        self.stance_models = StanceModels(self.boxes, kinematics)
        self.memory = FailureMemory()
        self.events: list[LoopEvent] = []
        self.pulls: list[dict[str, object]] = []
        self.executions = 0
        self._t0 = robot.time()
        self._looks = 0
        self._next_id = 0
        self._current: _LookState | None = None
        self._offered_below = 0  # ids below this were offered in earlier looks

    def __repr__(self) -> str:
        return f"RobotLoop(mode={self.mode!r}, policy={self.policy_name!r}, looks={self._looks})"

    @property
    def last(self) -> tuple[list[GraspAffordance], Segmentation | None, SelectionContext] | None:
        s = self._current
        return None if s is None else (s.labelled, s.offer.segmentation, s.context)

    # --- the log --------------------------------------------------------------------------

    def _on_phase(self, phase: object) -> None:
        """Tells the operator each phase of an execution as it is entered (not logged)."""
        t = self.robot.time() - self._t0
        self.operator.notify(LoopEvent(t, "phase", self.mode, str(phase), time.time()))

    def log(self, kind: str, detail: str = "", outcome: str | None = None) -> LoopEvent:
        t = self.robot.time() - self._t0
        e = LoopEvent(t, kind, self.mode, detail, time.time(), outcome)
        self.events.append(e)
        self.operator.notify(e)
        return e

    # --- look -------------------------------------------------------------------------------

    def look(self) -> Offer:
        """A burst of frames from where the head is now through the temporal filter, the robot's
        own arms filtered out of each; then the labels the mode needs."""
        from affordgrasp.execution import label_affordances
        from affordgrasp.execution._seen import SeenObstacles

        cfg, robot, source = self.config, self.robot, self.boxes["source"]
        first = robot.capture()
        scene = SceneSpec(first.T_robot_camera, source, first.intrinsics)
        pipeline = Pipeline(scene, config=cfg.pipeline, seed=self.seed * 1000 + self.executions)
        # The arms hold still during a look: one cover of the robot's own body serves all
        # frames, and only the spheres that reach into what the crop keeps matter.
        spheres = over_box(
            self.kinematics.body_spheres({a: robot.arm_joint_positions(a) for a in robot.arms}),
            source,
            cfg.pipeline.preprocess.above_rim,
        )
        frame = first
        cloud = self_filter(
            first.cloud_camera, first.T_robot_camera, spheres, intrinsics=first.intrinsics
        )
        result = pipeline.process(cloud)
        for _ in range(cfg.frames_per_look - 1):
            robot.wait(cfg.frame_interval_s)
            frame = robot.capture()
            cloud = self_filter(
                frame.cloud_camera, frame.T_robot_camera, spheres, intrinsics=frame.intrinsics
            )
            result = pipeline.process(cloud)
        seg = result.segmentation
        if seg is not None:
            self.memory.follow(seg.cloud.points, seg.labels)  # where the failed objects are now
        obstacles = None if seg is None else SeenObstacles(seg.cloud.points, seg.labels)
        context = SelectionContext(source, self.memory, seg)
        # Ids unique in the run: an id from an earlier look is stale.
        self._offered_below = self._next_id
        found = [a.with_(id=self._next_id + k) for k, a in enumerate(result.affordances)]
        self._next_id += len(found)
        rank = getattr(self.policy, "rank", None)
        todo, rest = list(found), []
        lazy = False
        if self.mode == "manual":
            todo, rest = [], list(found)
        elif self.mode == "autonomous":
            # Lazily (the default): in the policy's order until one is executable; what the
            # policy ranks out is not labelled at all.
            lazy = not cfg.label_all and rank is not None
            if rank is not None and lazy:
                todo = rank(todo, context)
                ranked = {id(a) for a in todo}
                rest = [a for a in found if id(a) not in ranked]
        # Labelled as the executor will take them: its pre-pose, lift and idle-arm parking.
        ex = self.executor.config
        done = label_affordances(
            todo,
            self.kinematics,
            q_current={arm: robot.arm_joint_positions(arm) for arm in robot.arms},
            prepose_offset=ex.prepose_offset,
            obstacles=obstacles,
            target_box=self.boxes["target"],
            lift_height=ex.lift_height,
            park_other=ex.park_other_arm,
            until=is_executable if lazy else None,
        )
        labelled = done + rest
        chosen = None
        if self.mode == "autonomous":
            # A ranking policy selects the first executable affordance of its ranking, where
            # the lazy labelling stopped: no second ranking.
            chosen = (
                next((a for a in done if is_executable(a)), None)
                if lazy
                else self.policy.select(labelled, context)
            )
        cloud_robot = PointCloud(
            frame.T_robot_camera.apply(cloud.points).astype(np.float32),
            cloud.colors,
            cloud.pixels,
            "robot",
        )
        pulls: tuple[PullOffer, ...] = ()
        plan = None
        none_green = not any(a.labels is not None and is_executable(a) for a in labelled)
        if self.mode == "manual" or (self.mode == "semi-autonomous" and none_green):
            if seg is not None and len(self.pulls) < cfg.max_pulls:
                plan = next_pull(seg, source, self.kinematics, robot, self.pulls, cfg.pull)
            if plan is not None:
                pulls = (PullOffer(self._next_id, plan[0], plan[1].arm),)
                self._next_id += 1
        offer = Offer(
            self._looks, self.mode, tuple(labelled), seg, frame, cloud_robot, scene, chosen, pulls
        )
        self._current = _LookState(offer, todo, lazy, context, obstacles, labelled, plan)
        self._looks += 1
        green = sum(a.labels is not None and is_executable(a) for a in labelled)
        self.log("look", f"look {offer.look}: {len(labelled)} affordances, {green} green")
        return offer

    # --- decide -----------------------------------------------------------------------------

    def decide(self, offer: Offer) -> Action:
        """The next action after ``offer``: the operator's decision in the manual and
        semi-autonomous modes, the policy's in the autonomous mode (unless the operator
        interrupts); a decision that cannot be carried out is refused, and nothing moves."""
        if self.mode == "autonomous":
            interrupt = self.operator.interrupt(offer)
            if interrupt is None:
                return self._autonomous()
            return self._apply(offer, interrupt)
        # A refused decision is asked again on the same look (its ids stay current), a few
        # times, before the loop looks again.
        for _ in range(ASKS_PER_LOOK):
            action = self._apply(offer, self.operator.decide(offer))
            if not (isinstance(action, NoAction) and action.refused):
                return action
        return action

    def _refuse(self, why: str) -> NoAction:
        self.log("refused", why)
        return NoAction(why, refused=True)

    def _apply(self, offer: Offer, d: Decision) -> Action:
        if isinstance(d, Stop):
            self.log("stop", d.reason)
            return Finish(d.reason)
        if isinstance(d, SwitchMode):
            try:
                new = check_mode(d.mode)
            except InputError as e:
                return self._refuse(str(e))
            old, self.mode = self.mode, new
            self.log("switch", f"{old} -> {new}")
            return NoAction(f"switched to {new}")
        if isinstance(d, Clear):
            self._offered_below = self._next_id  # every id offered so far is stale now
            self.log("clear", "affordances cleared; waiting for fresh frames")
            return NoAction("cleared")
        if isinstance(d, Choose):
            return self._choose(d)
        if isinstance(d, DrawLine):
            return self._line(offer, d)
        return self._refuse(f"not a decision the loop knows: {d!r}")

    def _choose(self, d: Choose) -> Action:
        s = self._current
        if not isinstance(d.id, int) or isinstance(d.id, bool):
            return self._refuse(f"an affordance id is an integer, got {d.id!r}")
        current = s is not None and d.id >= self._offered_below
        if current and s is not None and s.pull is not None and s.offer.pulls[0].id == d.id:
            pull, plan = s.pull
            self.log("choose", f"pull {d.id} with the {plan.arm} arm")
            return PullAction(pull, plan)
        if not current and 0 <= d.id < self._next_id:
            return self._refuse(
                f"affordance {d.id} is stale: it was offered before the latest look, clear "
                "or execution; choose from the current offer"
            )
        if self.mode != "semi-autonomous":
            return self._refuse(
                f"choosing an affordance by id is for the semi-autonomous mode, not {self.mode}"
            )
        a = s.offer.by_id(d.id) if current and s is not None else None
        if a is None:
            return self._refuse(f"no affordance has id {d.id}")
        if a.labels is None or not a.labels.feasible or a.labels.arm is None:
            why = "unlabelled" if a.labels is None else (a.labels.reason or "not reachable")
            return self._refuse(f"affordance {d.id} is red ({why}); choose a green one")
        self.log("choose", f"affordance {d.id} with the {a.labels.arm} arm")
        return GraspAction(a, a.labels.arm, self.mode, "operator")

    def _line(self, offer: Offer, d: DrawLine) -> Action:
        if self.mode != "manual":
            return self._refuse(f"a line on the image is for the manual mode, not {self.mode}")
        if self._current is None or self._current.offer is not offer:
            return self._refuse("the line was drawn on an image older than the latest look")
        try:
            a = manual_affordance(
                offer.cloud_robot,
                np.array(d.uv),
                box=self.boxes["source"],
                segmentation=offer.segmentation,
            )
        except InputError as e:
            return self._refuse(f"the line gives no grasp: {e}")
        a = a.with_(id=self._next_id)
        self._next_id += 1
        arm = self._arm_for(a)
        x, y, z = a.position
        self.log("line", f"grasp {a.id} at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m with the {arm} arm")
        return GraspAction(a, arm, self.mode, "line")

    def _arm_for(self, a: GraspAffordance) -> Arm:
        """The arm for a manual grasp: the one its labels take when some arm can (the executor
        then plans from them), else the arm on its side, which tries anyway; nothing is
        refused, and what cannot be planned fails in the execution with its reason."""
        from affordgrasp.execution import label_affordances

        ex = self.executor.config
        (labelled,) = label_affordances(
            [a],
            self.kinematics,
            q_current={arm: self.robot.arm_joint_positions(arm) for arm in self.robot.arms},
            prepose_offset=ex.prepose_offset,
            obstacles=None if self._current is None else self._current.obstacles,
            target_box=self.boxes["target"],
            lift_height=ex.lift_height,
            park_other=ex.park_other_arm,
        )
        labels = labelled.labels
        if labels is not None and labels.feasible and labels.arm is not None:
            return labels.arm
        return nearer_arm(self.robot, a)

    def _autonomous(self) -> Action:
        """The policy's choice; when there is none: another stance (mobile), a pull, or the end."""
        s = self._current
        assert s is not None
        chosen = s.offer.chosen
        if chosen is not None and chosen.labels is not None and chosen.labels.arm is not None:
            return GraspAction(chosen, chosen.labels.arm, self.mode, "policy")
        cfg = self.config
        seg = s.offer.segmentation
        if cfg.mobile:
            moved = grasp_from_another_stance(
                s.todo,
                cfg.stances,
                self.stance_models,
                self.robot,
                self.executor,
                self.boxes,
                seg,
                s.lazy,
            )
            if moved is not None:
                assert moved.in_base.labels is not None and moved.in_base.labels.arm is not None
                arm = moved.in_base.labels.arm
                return GraspAction(moved.affordance, arm, self.mode, "policy", stance=moved)
        skipped = getattr(self.policy, "skipped", None)
        if skipped is not None and only_flat_parts(
            s.labelled, skipped(s.labelled, s.context), seg, cfg.pipeline.extractor.min_points
        ):
            return Finish(ONLY_FLAT_PARTS)  # no pull makes a flat part graspable
        plan = None
        if seg is not None and len(self.pulls) < cfg.max_pulls:
            plan = next_pull(
                seg, self.boxes["source"], self.kinematics, self.robot, self.pulls, cfg.pull
            )
        if plan is None:
            note = (
                f"the episode's {cfg.max_pulls} pulls were made"
                if len(self.pulls) >= cfg.max_pulls
                else "no arm can pull any object away from a wall"
            )
            return Finish(NO_REACHABLE, pull_note=note)
        return PullAction(*plan)

    # --- act --------------------------------------------------------------------------------

    def act(self, action: GraspAction | PullAction) -> GraspOutcome | dict[str, object]:
        """Carry out a grasp (its outcome as the robot knows it) or a pull (its record)."""
        if isinstance(action, PullAction):
            report = self.executor.pull(
                action.plan, abort=self.operator.should_abort, on_phase=self._on_phase
            )
            record: dict[str, object] = {
                **action.pull.to_dict(),
                "arm": action.plan.arm,
                "outcome": report.outcome_hint,
                "robot_detail": report.detail,
            }
            self.pulls.append(record)
            if report.aborted:
                self.log("abort", f"pull aborted in {report.phase_reached}")
            self.log(
                "pull", f"{report.outcome_hint} with the {action.plan.arm} arm", report.outcome_hint
            )
            self._offered_below = self._next_id  # what was offered is stale after a pull
            return record
        out = self._execute(action)
        self.executions += 1
        if out.outcome != "placed":
            # The robot's own account: it knows it did not place anything.
            seg = self._current.offer.segmentation if self._current is not None else None
            self.memory.record_grasp(action.affordance, out.reason or "failed", seg)
        if out.outcome == "aborted":
            self.log("abort", f"aborted in {out.phase_reached}")
        said = (f": {out.reason}" if out.reason else "") + (
            f" ({out.detail})" if out.detail else ""
        )
        self.log("execution", f"{out.outcome}{said}", out.outcome)
        self._offered_below = self._next_id  # what was offered is stale after an execution
        return out

    def _execute(self, action: GraspAction) -> GraspOutcome:
        obstacles = self._current.obstacles if self._current is not None else None
        if action.stance is not None:
            return self._execute_at_stance(action, action.stance)
        t_start = self.robot.time()
        report = self.executor.execute(
            action.affordance,
            action.arm,
            target_box=self.boxes["target"],
            obstacles=obstacles,
            abort=self.operator.should_abort,
            on_phase=self._on_phase,
        )
        labels = action.affordance.labels
        return GraspOutcome(
            action,
            report.outcome_hint,
            report.reason,
            report.detail,
            str(report.phase_reached),
            self.robot.time() - t_start,
            report.held_reach,
            None if labels is None else labels.to_dict(),
        )

    def _execute_at_stance(self, action: GraspAction, g: _StanceGrasp) -> GraspOutcome:
        """Drive to the grasp's stance, execute it there in the platform's frame, drive back to
        the start stance."""
        from affordgrasp.execution import GraspExecutor
        from affordgrasp.execution._seen import SeenObstacles
        from affordgrasp.execution._stance import BaseFrameRobot, boxes_seen_from, route
        from affordgrasp.robot import drive_to

        robot = self.robot
        seg = None if self._current is None else self._current.offer.segmentation
        t_start = robot.time()
        home = Stance(0.0, 0.0)
        arrived = all(
            drive_to(robot, w.x, w.y, w.yaw, timeout_s=10.0) for w in route(home, g.stance)
        )
        # Where the platform really stands (odometry), for the poses the executor is given.
        T_odom_base = robot.base_pose()
        at = BaseFrameRobot(robot, T_odom_base)
        seen = boxes_seen_from({"target": self.boxes["target"]}, T_odom_base)
        obstacles = None if seg is None else SeenObstacles(at.to_base(seg.cloud.points), seg.labels)
        if arrived:
            executor = GraspExecutor(at, g.kinematics, config=g.config)
            report = executor.execute(
                g.in_base,
                action.arm,
                target_box=seen["target"],
                obstacles=obstacles,
                abort=self.operator.should_abort,
                on_phase=self._on_phase,
            )
            outcome, reason, detail = report.outcome_hint, report.reason, report.detail
            phase, held = str(report.phase_reached), report.held_reach
        else:
            outcome, reason, phase, held = "failed", "unreachable", "stance", None
            detail = f"the platform did not reach the stance {g.stance.to_list()}"
        here = robot.base_pose()
        yaw = float(np.arctan2(here.rotation()[1, 0], here.rotation()[0, 0]))
        for w in route(Stance(float(here.translation[0]), float(here.translation[1]), yaw), home):
            drive_to(robot, w.x, w.y, w.yaw, timeout_s=10.0)
        labels = g.in_base.labels
        return GraspOutcome(
            action,
            outcome,
            reason,
            detail,
            phase,
            robot.time() - t_start,
            held,
            None if labels is None else labels.to_dict(),
        )
