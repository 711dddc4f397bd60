"""One episode of the paper's protocol in the simulated cell: clear a box of its objects.

The robot side (perception, labels, selection, execution, failure memory) uses only what a real
robot has. Simulator ground truth enters in two places, both the referee's: judging each
execution (``judge``) and deciding that the box is empty, as the paper's referee did by looking.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from affordgrasp.affordances import GraspAffordance, PullAffordance, PullConfig, pull_affordances
from affordgrasp.errors import InputError
from affordgrasp.execution._stance import DEFAULT_STANCES, Stance
from affordgrasp.experiments._left import ONLY_FLAT_PARTS, only_flat_parts, what_is_left
from affordgrasp.experiments._referee import judge
from affordgrasp.experiments._results import EpisodeResult, GraspRecord
from affordgrasp.geometry import BoxSpec
from affordgrasp.io import SceneSpec
from affordgrasp.perception import Segmentation, self_filter
from affordgrasp.pipeline import Pipeline, PipelineConfig
from affordgrasp.robot import Robot
from affordgrasp.selection import FailureMemory, SelectionContext, get_policy, is_executable

if TYPE_CHECKING:
    from affordgrasp.execution import ArmKinematics, ExecutorConfig, GraspExecutor, PullPlan
    from affordgrasp.execution._stance import StanceModels

Mode = Literal["autonomous"]
MODES: tuple[str, ...] = ("autonomous",)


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
        if self.n_objects < 1 or self.frames_per_look < 1 or self.max_failures < 1:
            raise InputError(
                "EpisodeConfig needs n_objects, frames_per_look and max_failures >= 1, got "
                f"{self.n_objects}, {self.frames_per_look}, {self.max_failures}"
            )
        if self.max_sim_time_s <= 0 or self.frame_interval_s < 0 or self.settle_s < 0:
            raise InputError("EpisodeConfig times must be positive")
        if self.max_pulls < 0:
            raise InputError(f"EpisodeConfig.max_pulls must be >= 0, got {self.max_pulls}")
        from affordgrasp.sim.objects import OBJECT_SETS

        if self.object_set not in OBJECT_SETS:
            raise InputError(
                f"unknown object set {self.object_set!r}; known sets: {', '.join(OBJECT_SETS)}"
            )


def _over_box(spheres: NDArray[np.float64], box: BoxSpec, above_rim: float) -> NDArray[np.float64]:
    """The spheres (K, 4) that reach into ``box``'s inner volume or up to ``above_rim`` m above
    its rim: the only part of a frame the pipeline keeps."""
    local = box.to_box_frame(spheres[:, :3])
    half = np.asarray(box.size) / 2
    r = spheres[:, 3]
    keep = (np.abs(local[:, 0]) <= half[0] + r) & (np.abs(local[:, 1]) <= half[1] + r)
    keep &= (local[:, 2] >= -half[2] - r) & (local[:, 2] <= half[2] + above_rim + r)
    return spheres[keep]


# A pull repeats an earlier one when its contact lies this close to the earlier contact, m: an
# object a pull moved further than this gets another pull from where it is now.
REPEATED_PULL = 0.02


def _repeats(pull: PullAffordance, done: dict[str, object]) -> bool:
    """Whether ``pull`` would do again the earlier pull ``done`` (its RESULT.json record)."""
    contact = np.asarray(done["contact"], dtype=np.float64)
    direction = np.asarray(done["direction"], dtype=np.float64)
    return (
        done.get("tool", "palm") == pull.tool
        and float(direction @ pull.direction) > 0.9
        and float(np.linalg.norm(contact - pull.contact)) < REPEATED_PULL
    )


def _next_pull(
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
        if any(_repeats(pull, d) for d in done):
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


def _grasp_from_another_stance(
    candidates: Sequence[GraspAffordance],
    cfg: EpisodeConfig,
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
    for stance in cfg.stances:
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


def _execute_at_stance(
    g: _StanceGrasp,
    robot: Robot,
    cell: Any,
    memory: FailureMemory,
    seg: Segmentation | None,
    cfg: EpisodeConfig,
    index: int,
    t0: float,
) -> GraspRecord:
    """Drive to the grasp's stance, execute it there in the platform's frame, drive back to the
    start stance, and judge it (referee: ground truth)."""
    from affordgrasp.execution import GraspExecutor
    from affordgrasp.execution._seen import SeenObstacles
    from affordgrasp.execution._stance import BaseFrameRobot, boxes_seen_from, route
    from affordgrasp.robot import drive_to

    assert g.in_base.labels is not None and g.in_base.labels.arm is not None
    arm = g.in_base.labels.arm
    before = cell.object_states()
    t_start = robot.time()
    home = Stance(0.0, 0.0)
    arrived = all(drive_to(robot, w.x, w.y, w.yaw, timeout_s=10.0) for w in route(home, g.stance))
    # Where the platform really stands (odometry), for the poses the executor is given.
    T_odom_base = robot.base_pose()
    at = BaseFrameRobot(robot, T_odom_base)
    seen = boxes_seen_from({"target": cell.target_box}, T_odom_base)
    obstacles = None if seg is None else SeenObstacles(at.to_base(seg.cloud.points), seg.labels)
    if arrived:
        executor = GraspExecutor(at, g.kinematics, config=g.config)
        report = executor.execute(g.in_base, arm, target_box=seen["target"], obstacles=obstacles)
        reason, detail, outcome = report.reason, report.detail, report.outcome_hint
        phase, held = str(report.phase_reached), report.held_reach
    else:
        reason, detail, outcome, phase, held = (
            "unreachable",
            f"the platform did not reach the stance {g.stance.to_list()}",
            "failed",
            "stance",
            None,
        )
    here = robot.base_pose()
    yaw = float(np.arctan2(here.rotation()[1, 0], here.rotation()[0, 0]))
    for w in route(Stance(float(here.translation[0]), float(here.translation[1]), yaw), home):
        drive_to(robot, w.x, w.y, w.yaw, timeout_s=10.0)
    robot.wait(cfg.settle_s)
    verdict = judge(before, cell.object_states(), robot_reason=reason)
    if outcome != "placed":
        memory.record_grasp(g.affordance, reason or "failed", seg)
    return GraspRecord(
        index=index,
        affordance={**g.affordance.to_dict(), "labels": g.in_base.labels.to_dict()},
        arm=arm,
        success=verdict.success,
        reason=verdict.reason,
        objects_placed=verdict.objects_placed,
        phase_reached=phase,
        sim_time_s=robot.time() - t0,
        duration_s=robot.time() - t_start,
        robot_detail=detail,
        held_reach=held,
        stance=g.stance.to_list(),
    )


@dataclass
class Look:
    """What the robot saw and decided before one execution (for reports and the console)."""

    affordances: list[GraspAffordance]
    segmentation: Segmentation | None
    scene: SceneSpec
    rgb: Image.Image | None
    chosen: GraspAffordance | None


def run_episode(
    *,
    seed: int,
    mode: str = "autonomous",
    policy: str = "clearance",
    objects: Sequence[str | Path] = (),
    config: EpisodeConfig | None = None,
    on_grasp: Callable[[GraspRecord], None] | None = None,
    on_look: Callable[[Look], None] | None = None,
    on_start: Callable[[object], None] | None = None,
    on_pull: Callable[[dict[str, object]], None] | None = None,
) -> EpisodeResult:
    """Run one episode: build and settle a seeded scene, then look, select, execute, judge
    until the box is empty or a cancel rule fires.

    Args:
        seed: Seeds the objects, the pile, the camera noise and the robot's random choices.
        mode: Operational mode; "autonomous" (a selection policy decides).
        policy: Registered selection policy (``affordgrasp.selection.policy_names()``).
        objects: User object files (OBJ, STL, URDF); generated objects fill up to n_objects.
        config: Episode rules.
        on_grasp: Called with each judged execution as it happens.
        on_look: Called with what the robot saw before each selection.
        on_start: Called with the settled cell before the first look (pictures, recorders).
    """
    from affordgrasp.execution import ArmKinematics, GraspExecutor, label_affordances
    from affordgrasp.execution._seen import SeenObstacles
    from affordgrasp.execution._stance import StanceModels
    from affordgrasp.sim.cell import CellConfig, build_scene
    from affordgrasp.sim.objects import generate_objects, load_object, object_set_kinds
    from affordgrasp.sim.sim_robot import SimRobot

    if mode not in MODES:
        raise InputError(f"unknown mode {mode!r}; this build runs {', '.join(MODES)}")
    cfg = config if config is not None else EpisodeConfig()
    selection = get_policy(policy)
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
    # The colour image only for whoever watches the looks: the robot decides from depth.
    robot = SimRobot(cell, camera_noise_seed=seed, colour=on_look is not None)
    kinematics = ArmKinematics({"source": cell.source_box, "target": cell.target_box})
    executor = GraspExecutor(robot, kinematics)
    boxes = {"source": cell.source_box, "target": cell.target_box}
    stance_models = StanceModels(boxes, kinematics)
    memory = FailureMemory()
    grasps: list[GraspRecord] = []
    pulls: list[dict[str, object]] = []
    # Referee: the objects that count are those that settled in the source box.
    total = sum(s.in_box for s in cell.object_states())
    canceled: str | None = None
    pull_note: str | None = None
    # The last look, for the account of what is left: affordances as labelled, segmentation,
    # and the policy's context.
    last: tuple[list[GraspAffordance], Segmentation | None, SelectionContext] | None = None
    t0 = robot.time()
    while True:
        states = cell.object_states()  # referee's view, ground truth
        if not any(s.in_box for s in states):
            break
        failures = sum(not g.success for g in grasps)
        if failures >= cfg.max_failures:
            canceled = f"{cfg.max_failures} failed grasps"
            break
        if robot.time() - t0 >= cfg.max_sim_time_s:
            canceled = f"{cfg.max_sim_time_s / 60:.0f} minutes of simulated time"
            break
        # Look: the temporal filter over a burst of frames from where the head is now.
        # The robot's own arms and hands are filtered out of every frame (self filter).
        first = robot.capture()
        scene = SceneSpec(first.T_robot_camera, cell.source_box, first.intrinsics)
        pipeline = Pipeline(scene, config=cfg.pipeline, seed=seed * 1000 + len(grasps))
        # The arms hold still during a look: one cover of the robot's own body serves all
        # frames (its self-model at the measured joint positions), and only the spheres that
        # reach into what the crop keeps matter.
        spheres = _over_box(
            kinematics.body_spheres({arm: robot.arm_joint_positions(arm) for arm in robot.arms}),
            cell.source_box,
            cfg.pipeline.preprocess.above_rim,
        )
        result = pipeline.process(
            self_filter(
                first.cloud_camera, first.T_robot_camera, spheres, intrinsics=first.intrinsics
            )
        )
        rgb = first.rgb
        for _ in range(cfg.frames_per_look - 1):
            robot.wait(cfg.frame_interval_s)
            frame = robot.capture()
            cloud = self_filter(
                frame.cloud_camera, frame.T_robot_camera, spheres, intrinsics=frame.intrinsics
            )
            result = pipeline.process(cloud)
            rgb = frame.rgb
        seg = result.segmentation
        if seg is not None:
            memory.follow(seg.cloud.points, seg.labels)  # where the failed objects are now
        obstacles = None if seg is None else SeenObstacles(seg.cloud.points, seg.labels)
        context = SelectionContext(cell.source_box, memory, seg)
        # Lazily (the default): in the policy's order until one is executable; what the
        # policy ranks out is not labelled at all.
        rank = getattr(selection, "rank", None)
        lazy = not cfg.label_all and rank is not None
        todo, rest = list(result.affordances), []
        if rank is not None and lazy:
            todo = rank(todo, context)
            ranked = {id(a) for a in todo}
            rest = [a for a in result.affordances if id(a) not in ranked]
        # Labelled as the executor will take them: its pre-pose, lift and idle-arm parking.
        done = label_affordances(
            todo,
            kinematics,
            q_current={arm: robot.arm_joint_positions(arm) for arm in robot.arms},
            prepose_offset=executor.config.prepose_offset,
            obstacles=obstacles,
            target_box=cell.target_box,
            lift_height=executor.config.lift_height,
            park_other=executor.config.park_other_arm,
            until=is_executable if lazy else None,
        )
        labelled = done + rest
        last = (labelled, seg, context)
        # A ranking policy selects the first executable affordance of its ranking
        # (``SelectionPolicy``), where the lazy labelling stopped: no second ranking.
        chosen = (
            next((a for a in done if is_executable(a)), None)
            if lazy
            else selection.select(labelled, context)
        )
        if on_look is not None:
            on_look(Look(labelled, seg, scene, rgb, chosen))
        if cfg.mobile and (chosen is None or chosen.labels is None or chosen.labels.arm is None):
            moved = _grasp_from_another_stance(
                todo, cfg, stance_models, robot, executor, boxes, seg, lazy
            )
            if moved is not None:
                record = _execute_at_stance(moved, robot, cell, memory, seg, cfg, len(grasps), t0)
                grasps.append(record)
                if on_grasp is not None:
                    on_grasp(record)
                continue
        if chosen is None or chosen.labels is None or chosen.labels.arm is None:
            skipped = getattr(selection, "skipped", None)
            if skipped is not None and only_flat_parts(
                labelled, skipped(labelled, context), seg, cfg.pipeline.extractor.min_points
            ):
                canceled = ONLY_FLAT_PARTS  # no pull makes a flat part graspable
                break
            plan = None
            if seg is not None and len(pulls) < cfg.max_pulls:
                plan = _next_pull(seg, cell.source_box, kinematics, robot, pulls, cfg.pull)
            if plan is None:
                canceled = "no reachable affordance"
                pull_note = (
                    f"the episode's {cfg.max_pulls} pulls were made"
                    if len(pulls) >= cfg.max_pulls
                    else "no arm can pull any object away from a wall"
                )
                break
            pull, pull_plan = plan
            pull_report = executor.pull(pull_plan)
            robot.wait(cfg.settle_s)
            pulls.append(
                {
                    **pull.to_dict(),
                    "arm": pull_plan.arm,
                    "outcome": pull_report.outcome_hint,
                    "robot_detail": pull_report.detail,
                    "sim_time_s": round(robot.time() - t0, 3),
                }
            )
            if on_pull is not None:
                on_pull(pulls[-1])
            continue
        arm = chosen.labels.arm
        before = cell.object_states()
        report = executor.execute(chosen, arm, target_box=cell.target_box, obstacles=obstacles)
        robot.wait(cfg.settle_s)
        verdict = judge(before, cell.object_states(), robot_reason=report.reason)
        if report.outcome_hint != "placed":
            # The robot's own account: it knows it did not place anything.
            memory.record_grasp(chosen, report.reason or "failed", seg)
        record = GraspRecord(
            index=len(grasps),
            affordance=chosen.to_dict(),
            arm=arm,
            success=verdict.success,
            reason=verdict.reason,
            objects_placed=verdict.objects_placed,
            phase_reached=str(report.phase_reached),
            sim_time_s=robot.time() - t0,
            duration_s=report.duration_s,
            robot_detail=report.detail,
            held_reach=report.held_reach,
        )
        grasps.append(record)
        if on_grasp is not None:
            on_grasp(record)
    final = cell.object_states()
    cleared = sum(s.in_target for s in final)
    left: list[dict[str, object]] = []
    if last is not None and any(s.in_box for s in final):  # the referee says objects remain
        affs, seg_last, ctx = last
        skipped = getattr(selection, "skipped", None)
        pairs = skipped(affs, ctx) if skipped is not None else []
        left = what_is_left(affs, pairs, seg_last, cell.source_box)
    ok = sum(g.success for g in grasps)
    return EpisodeResult(
        mode=mode,
        seed=seed,
        policy=policy,
        objects_total=total,
        objects_cleared=cleared,
        grasp_executions=len(grasps),
        successful_grasps=ok,
        failed_grasps=len(grasps) - ok,
        sim_time_s=robot.time() - t0,
        wall_time_s=time.perf_counter() - wall0,
        canceled=canceled,
        grasps=grasps,
        objects=[s.to_dict() for s in final],
        pulls=pulls,
        left=left,
        pull_note=pull_note,
        object_set=cfg.object_set,
    )
