"""One episode of the paper's protocol in the simulated cell: clear a box of its objects.

The experiment drives the robot loop (``affordgrasp.loop.RobotLoop``: look, label, decide, act)
but is not inside it: it builds and settles the scene, applies the cancel rules and keeps the
results. The robot side uses only what a real robot has. Simulator ground truth enters in three
places: the referee's, judging each execution (``judge``) and deciding that the box is empty,
as the paper's referee did by looking; and the scripted operators' (``experiments._operators``),
which stand in for a person's understanding of the scene.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from affordgrasp.affordances import GraspAffordance, PullConfig
from affordgrasp.errors import InputError
from affordgrasp.execution._stance import DEFAULT_STANCES, Stance
from affordgrasp.experiments._left import what_is_left
from affordgrasp.experiments._referee import judge
from affordgrasp.experiments._results import EpisodeResult, GraspRecord
from affordgrasp.io import SceneSpec
from affordgrasp.loop import (
    MODES,
    Finish,
    GraspAction,
    GraspOutcome,
    LoopConfig,
    NoAction,
    Offer,
    Operator,
    PolicyOperator,
    RobotLoop,
    check_mode,
)
from affordgrasp.perception import Segmentation
from affordgrasp.pipeline import PipelineConfig
from affordgrasp.robot import Robot

__all__ = ["MAX_IDLE_LOOKS", "MODES", "EpisodeConfig", "Look", "OperatorFactory", "run_episode"]

# The episode is canceled when this many looks in a row end without an action: an operator
# whose every decision is refused, or who only clears.
MAX_IDLE_LOOKS = 20

# Builds the operator of an episode from the settled cell (which only a scripted operator may
# read, for its ground truth) and the episode's seed.
OperatorFactory = Callable[[Any, int], Operator]


@dataclass(frozen=True, kw_only=True)
class EpisodeConfig:
    """The paper's episode rules and how the robot looks at the box.

    Attributes:
        n_objects: Objects in the box (the paper: 6); user objects count towards it.
        object_set: The generated objects' kinds (``OBJECT_SETS``): "full", every kind, or
            "paper", the pipes, elbows, tees and cable canals of the paper's experiments.
        frames_per_look: Camera frames the temporal filter sees before each selection.
        frame_interval_s: Robot time between two frames of a look, s.
        max_failures: Cancel after this many failed grasp executions (the paper: 10).
        max_sim_time_s: Cancel after this much robot time, s (the paper: 10 min).
        settle_s: Robot time given to the scene after an execution before it is judged, s.
        sleep: Let resting bodies sleep in the physics (``CellConfig.sleep``, woken by any
            contact): a pile at rest costs nothing while the arm moves.
        pipeline: Perception and affordance settings.
        max_pulls: Beyond the paper: when no grasp is left, pull an object lying against a
            wall away from it (``PullAffordance``) and look again, at most this many times
            per episode; 0 keeps the paper's protocol. Pulls are not grasp executions.
        pull: Which objects get pulls and how far.
        mobile: Beyond the paper: the platform drives (``CellConfig.mobile_base``). When no
            grasp is executable from where it stands, the candidates are labelled from each of
            ``stances`` in turn; the first executable one is taken from there (the platform
            drives to it, and back after). The cell's physics differ from a fixed platform's.
        stances: Stances to try, odometry frame (the start stance first).
        label_all: Label every affordance of a look (what an operator's view shows, green and
            red). False labels lazily when the policy can rank (``SelectionPolicy``): in its
            order until one is executable, which chooses the same grasp for a fraction of the
            inverse kinematics; the other affordances of the look stay unlabelled.
    """

    n_objects: int = 6
    object_set: str = "full"
    frames_per_look: int = 10
    frame_interval_s: float = 0.05
    max_failures: int = 10
    max_sim_time_s: float = 600.0
    settle_s: float = 0.5
    sleep: bool = True
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    max_pulls: int = 12
    pull: PullConfig = field(default_factory=PullConfig)
    label_all: bool = False
    mobile: bool = False
    stances: tuple[Stance, ...] = DEFAULT_STANCES

    def __post_init__(self) -> None:
        if self.n_objects < 1 or self.max_failures < 1:
            raise InputError(
                "EpisodeConfig needs n_objects and max_failures >= 1, got "
                f"{self.n_objects}, {self.max_failures}"
            )
        if self.max_sim_time_s <= 0 or self.settle_s < 0:
            raise InputError("EpisodeConfig times must be positive")
        self.loop_config()  # the loop's rules check their own fields
        from affordgrasp.sim.objects import OBJECT_SETS

        if self.object_set not in OBJECT_SETS:
            raise InputError(
                f"unknown object set {self.object_set!r}; known sets: {', '.join(OBJECT_SETS)}"
            )

    def loop_config(self) -> LoopConfig:
        """The robot loop's part of these rules."""
        return LoopConfig(
            frames_per_look=self.frames_per_look,
            frame_interval_s=self.frame_interval_s,
            pipeline=self.pipeline,
            max_pulls=self.max_pulls,
            pull=self.pull,
            label_all=self.label_all,
            mobile=self.mobile,
            stances=self.stances,
        )


@dataclass
class Look:
    """What the robot saw and decided before one execution (for reports and the console)."""

    affordances: list[GraspAffordance]
    segmentation: Segmentation | None
    scene: SceneSpec
    rgb: Image.Image | None
    chosen: GraspAffordance | None


def _look(offer: Offer) -> Look:
    return Look(
        list(offer.affordances), offer.segmentation, offer.scene, offer.frame.rgb, offer.chosen
    )


def _operator(operator: str | OperatorFactory, mode: str, cell: Any, seed: int) -> Operator:
    """The episode's operator: ``"scripted"`` (the scripted operators of ``_operators``),
    ``"policy"`` (none: the policy decides, no one aborts), ``"default"`` (scripted for the
    manual and semi-autonomous modes, the policy for the autonomous one), or a factory."""
    if callable(operator):
        return operator(cell, seed)
    if operator == "default":
        operator = "policy" if mode == "autonomous" else "scripted"
    if operator == "policy":
        return PolicyOperator()
    from affordgrasp.experiments._operators import ScriptedOperator

    return ScriptedOperator(cell, seed=seed)


OPERATORS = ("default", "policy", "scripted")


def run_episode(
    *,
    seed: int,
    mode: str = "autonomous",
    policy: str = "clearance",
    objects: Sequence[str | Path] = (),
    config: EpisodeConfig | None = None,
    operator: str | OperatorFactory = "default",
    on_grasp: Callable[[GraspRecord], None] | None = None,
    on_look: Callable[[Look], None] | None = None,
    on_start: Callable[[object], None] | None = None,
    on_pull: Callable[[dict[str, object]], None] | None = None,
    on_robot: Callable[[Robot], None] | None = None,
) -> EpisodeResult:
    """Run one episode: build and settle a seeded scene, then drive the robot loop (look,
    decide, act) and judge each execution until the box is empty or a cancel rule fires.

    Args:
        seed: Seeds the objects, the pile, the camera noise and the robot's random choices.
        mode: Operational mode of the first decision (``MODES``); the operator may switch.
        policy: Selection policy of the autonomous mode (``affordgrasp.selection.policy_names()``).
        objects: User object files (OBJ, STL, URDF); generated objects fill up to n_objects.
        config: Episode rules.
        operator: Who decides in the manual and semi-autonomous modes (see ``_operator``).
        on_grasp: Called with each judged execution as it happens.
        on_look: Called with what the robot saw before each decision.
        on_start: Called with the settled cell before the first look (pictures, recorders).
        on_pull: Called with each pull's record.
        on_robot: Called with the robot once it is built, before the first look, on the
            episode's thread (the console watches its joint states: ``ConsoleOperator.watch``).
    """
    from affordgrasp.execution import ArmKinematics
    from affordgrasp.selection import get_policy
    from affordgrasp.sim.cell import CellConfig, build_scene
    from affordgrasp.sim.objects import generate_objects, load_object, object_set_kinds
    from affordgrasp.sim.sim_robot import SimRobot

    first_mode = check_mode(mode)
    get_policy(policy)  # an unknown policy fails before the scene is built
    if isinstance(operator, str) and operator not in OPERATORS:
        raise InputError(
            f"unknown operator {operator!r}; choose one of {', '.join(OPERATORS)} or pass a "
            "factory (the terminal operator is one: affordgrasp run --operator terminal)"
        )
    cfg = config if config is not None else EpisodeConfig()
    wall0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    specs = [load_object(f).renamed(f"user{i}_{Path(f).stem}") for i, f in enumerate(objects)]
    if len(specs) < cfg.n_objects:
        specs += generate_objects(
            rng, cfg.n_objects - len(specs), kinds=object_set_kinds(cfg.object_set)
        )
    cell, _ = build_scene(
        specs, seed=rng, config=CellConfig(robot=True, sleep=cfg.sleep, mobile_base=cfg.mobile)
    )
    if on_start is not None:
        on_start(cell)
    # The colour image for whoever watches the looks or draws on them: the robot decides
    # from depth.
    robot = SimRobot(cell, camera_noise_seed=seed, colour=on_look is not None or callable(operator))
    if on_robot is not None:
        on_robot(robot)
    kinematics = ArmKinematics({"source": cell.source_box, "target": cell.target_box})
    loop = RobotLoop(
        robot,
        kinematics,
        {"source": cell.source_box, "target": cell.target_box},
        operator=_operator(operator, first_mode, cell, seed),
        mode=first_mode,
        policy=policy,
        config=cfg.loop_config(),
        seed=seed,
    )
    grasps: list[GraspRecord] = []
    # Referee: the objects that count are those that settled in the source box.
    total = sum(s.in_box for s in cell.object_states())
    canceled: str | None = None
    pull_note: str | None = None
    idle = 0
    t0 = robot.time()
    while True:
        if not any(s.in_box for s in cell.object_states()):  # referee's view, ground truth
            break
        failures = sum(not g.success for g in grasps)
        if failures >= cfg.max_failures:
            canceled = f"{cfg.max_failures} failed grasps"
            break
        if robot.time() - t0 >= cfg.max_sim_time_s:
            canceled = f"{cfg.max_sim_time_s / 60:.0f} minutes of simulated time"
            break
        if idle >= MAX_IDLE_LOOKS:
            canceled = f"no action in {MAX_IDLE_LOOKS} looks in a row"
            break
        offer = loop.look()
        if on_look is not None:
            on_look(_look(offer))
        action = loop.decide(offer)
        if isinstance(action, Finish):
            canceled, pull_note = action.reason, action.pull_note
            break
        if isinstance(action, NoAction):
            idle += 1
            continue
        idle = 0
        before = cell.object_states()
        outcome = loop.act(action)
        robot.wait(cfg.settle_s)
        if isinstance(outcome, dict):  # a pull
            outcome["sim_time_s"] = round(robot.time() - t0, 3)
            if on_pull is not None:
                on_pull(outcome)
            continue
        assert isinstance(action, GraspAction)
        record = _record(
            len(grasps), action, outcome, before, cell.object_states(), robot.time() - t0
        )
        grasps.append(record)
        if on_grasp is not None:
            on_grasp(record)
    final = cell.object_states()
    left: list[dict[str, object]] = []
    if loop.last is not None and any(s.in_box for s in final):  # the referee: objects remain
        affs, seg_last, ctx = loop.last
        skipped = getattr(loop.policy, "skipped", None)
        pairs = skipped(affs, ctx) if skipped is not None else []
        left = what_is_left(affs, pairs, seg_last, cell.source_box)
    ok = sum(g.success for g in grasps)
    return EpisodeResult(
        mode=first_mode,
        seed=seed,
        policy=policy,
        objects_total=total,
        objects_cleared=sum(s.in_target for s in final),
        grasp_executions=len(grasps),
        successful_grasps=ok,
        failed_grasps=len(grasps) - ok,
        sim_time_s=robot.time() - t0,
        wall_time_s=time.perf_counter() - wall0,
        canceled=canceled,
        grasps=grasps,
        objects=[s.to_dict() for s in final],
        pulls=loop.pulls,
        left=left,
        pull_note=pull_note,
        object_set=cfg.object_set,
        events=[e.to_dict() for e in loop.events if e.kind != "look"],
    )


def _record(
    index: int,
    action: GraspAction,
    outcome: GraspOutcome,
    before: Sequence[Any],
    after: Sequence[Any],
    sim_time_s: float,
) -> GraspRecord:
    """The referee's judgement of one execution (ground truth: the objects before and after)."""
    verdict = judge(before, after, robot_reason=outcome.reason)
    affordance = action.affordance.to_dict()
    if action.stance is not None:
        affordance["labels"] = outcome.labels
    return GraspRecord(
        index=index,
        affordance=affordance,
        arm=action.arm,
        success=verdict.success,
        reason=verdict.reason,
        objects_placed=verdict.objects_placed,
        phase_reached=outcome.phase_reached,
        sim_time_s=sim_time_s,
        duration_s=outcome.duration_s,
        robot_detail=outcome.detail,
        held_reach=outcome.held_reach,
        stance=None if action.stance is None else action.stance.stance.to_list(),
        mode=action.mode,
        by=action.by,
    )
