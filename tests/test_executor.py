"""The grasp executor on the simulated ARMAR-6: real physics, one pipe in the source box.

Ground truth (object poses, contacts) is used here only to set the scene up and to judge what
happened; the executor itself sees joint positions, the wrist F/T sensor and hand closure.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("mink")
pytest.importorskip("armar")

from affordgrasp.affordances import GraspAffordance, grasp_frame  # noqa: E402
from affordgrasp.execution import (  # noqa: E402
    ArmKinematics,
    ExecutionReport,
    ExecutorConfig,
    GraspExecutor,
    Phase,
    SeenObstacles,
    held_extent,
    held_points,
    label_affordances,
    wall_crossing,
)
from affordgrasp.geometry import SE3, BoxSpec, quaternion_from_matrix  # noqa: E402
from affordgrasp.io import SceneSpec  # noqa: E402
from affordgrasp.pipeline import Pipeline  # noqa: E402
from affordgrasp.sim.cell import Cell, CellConfig  # noqa: E402
from affordgrasp.sim.objects import ObjectSpec, Part, body_name  # noqa: E402
from affordgrasp.sim.sim_robot import SimRobot  # noqa: E402

pytestmark = pytest.mark.sim

ARM = "right"
OTHER = "left"
PIPE_RADIUS = 0.03
# Where the test lays the pipe: along the robot's x, left of the box centre, on the floor.
PIPE_XY = (0.62, 0.08)


def _pipe(radius: float = PIPE_RADIUS, wall: float = 0.004, length: float = 0.16) -> ObjectSpec:
    """A hollow PVC pipe along its z axis: a ring of 12 boxes, as the object generator builds."""
    n = 12
    parts = []
    for k in range(n):
        a = 2 * np.pi * k / n
        r = radius - wall / 2
        c, s = np.cos(a), np.sin(a)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        half_w = radius * np.tan(np.pi / n)
        parts.append(
            Part(
                "box",
                (wall / 2, half_w, length / 2),
                (r * c, r * s, 0.0),
                tuple(quaternion_from_matrix(R)),  # type: ignore[arg-type]
            )
        )
    return ObjectSpec(
        name="pipe",
        kind="pipe",
        parts=tuple(parts),
        mass=0.25,
        friction=0.6,
        color=(0.85, 0.42, 0.12, 1.0),
        source="test",
    )


@dataclass
class World:
    cell: Cell
    robot: SimRobot
    kinematics: ArmKinematics
    executor: GraspExecutor
    snapshot: np.ndarray
    grasp: GraspAffordance
    pipe_geoms: np.ndarray
    hand_geoms: np.ndarray  # the executing arm's hand and links, in the cell's model
    notes: dict[str, float] = field(default_factory=dict)

    def restore(self) -> None:
        """Back to the settled scene with the robot at home (test set-up, not robot action)."""
        m, d = self.cell.model, self.cell.data
        mujoco.mj_setState(m, d, self.snapshot, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(m, d)

    def pipe_state(self) -> tuple[np.ndarray, bool, bool]:
        """Ground truth: the pipe's centre of mass, in the source box, in the target box."""
        s = self.cell.object_states()[0]
        return s.com, s.in_box, s.in_target

    def hand_touches_pipe(self) -> bool:
        d = self.cell.data
        for c in d.contact[: d.ncon]:
            g1, g2 = c.geom1, c.geom2
            if (self.hand_geoms[g1] and self.pipe_geoms[g2]) or (
                self.hand_geoms[g2] and self.pipe_geoms[g1]
            ):
                return True
        return False

    def first_contact_of_hand(self) -> Callable[[], str | None]:
        """Names of what the hand or arm touches now (ground truth), or None."""

        def probe() -> str | None:
            m, d = self.cell.model, self.cell.data
            for c in d.contact[: d.ncon]:
                g1, g2 = int(c.geom1), int(c.geom2)
                if self.hand_geoms[g1] != self.hand_geoms[g2]:
                    other = g2 if self.hand_geoms[g1] else g1
                    return str(m.geom(other).name)
            return None

        return probe


def _lay_pipe(
    cell: Cell, xy: tuple[float, float], *, target: bool = False, along: str = "x"
) -> None:
    """Test set-up, as a person would: lay the pipe along x (or y) on the floor of the source
    (or the target) box at ``xy``."""
    m, d = cell.model, cell.data
    body = m.body(body_name(cell.objects[0])).id
    qadr = m.jnt_qposadr[m.body_jntadr[body]]
    vadr = m.jnt_dofadr[m.body_jntadr[body]]
    R_robot_pipe = (  # the pipe's axis -> x or y
        np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
        if along == "x"
        else np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    )
    box = cell.target_box if target else cell.source_box
    d.qpos[qadr : qadr + 3] = [xy[0], xy[1], box.floor_z + PIPE_RADIUS + 0.002]
    d.qpos[qadr + 3 : qadr + 7] = quaternion_from_matrix(R_robot_pipe)
    d.qvel[vadr : vadr + 6] = 0.0
    mujoco.mj_forward(m, d)
    assert cell.settle(max_time=1.0).settled


@pytest.fixture(scope="module")
def world() -> World:
    rng = np.random.default_rng(0)
    cell = Cell([_pipe()], config=CellConfig(robot=True))
    cell.drop_objects(rng)
    _lay_pipe(cell, PIPE_XY)
    robot = SimRobot(cell, camera_noise_seed=1)
    kinematics = ArmKinematics({"source_box": cell.source_box, "target_box": cell.target_box})
    executor = GraspExecutor(robot, kinematics)
    m = cell.model
    snapshot = np.zeros(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(m, cell.data, snapshot, mujoco.mjtState.mjSTATE_INTEGRATION)
    # Ground-truth grasp for the tests that are about execution, not perception: the centre
    # 1 cm below the pipe's top, fingers closing across it.
    state = cell.object_states()[0]
    top = float(state.aabb_max[2])
    T = grasp_frame(
        np.array([state.com[0], state.com[1], top - 0.01]),
        np.array([0.0, 0.0, -1.0]),
        np.array([0.0, 1.0, 0.0]),
    )
    grasp = GraspAffordance(T, width=2 * PIPE_RADIUS + 0.01)
    body_names = [
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(b)) or "" for b in m.geom_bodyid
    ]
    pipe_geoms = np.array([n == body_name(cell.objects[0]) for n in body_names])
    hand_geoms = np.array([n.startswith(f"armar6/{ARM}_") for n in body_names])
    return World(cell, robot, kinematics, executor, snapshot, grasp, pipe_geoms, hand_geoms)


def _assert_recovered(
    world: World,
    report: ExecutionReport,
    q_initial: np.ndarray,
    q_initial_other: np.ndarray | None = None,
) -> None:
    robot = world.robot
    assert report.returned
    assert robot.hand_command(ARM) == 0.0
    assert robot.hand_closure(ARM) < 0.1, "the hand should be open"
    error = np.max(np.abs(robot.arm_joint_positions(ARM) - q_initial))
    assert error < 0.02, f"arm {error:.4f} rad from its initial pose"
    if q_initial_other is not None:
        other = np.max(np.abs(robot.arm_joint_positions(OTHER) - q_initial_other))
        assert other < 0.02, f"the idle arm is {other:.4f} rad from its initial pose"
    assert not world.hand_touches_pipe(), "the pipe is still in the hand"
    com, _, _ = world.pipe_state()
    assert np.linalg.norm(com - robot.tcp_pose(ARM).translation) > 0.15


def test_pick_and_place_from_the_pipeline_puts_the_pipe_in_the_target_box(world: World) -> None:
    """Head-camera frames -> pipeline -> labels -> executor: the pipe ends in the target box,
    the hand open, the arm back home; a pick-and-place takes 10-20 s simulated."""
    world.restore()
    robot, cell = world.robot, world.cell
    frames = [robot.capture() for _ in range(5)]
    pipeline = Pipeline(SceneSpec(frames[0].T_robot_camera, cell.source_box, frames[0].intrinsics))
    for frame in frames:
        result = pipeline.process(frame.cloud_camera)
    q_now = {arm: robot.arm_joint_positions(arm) for arm in robot.arms}
    labelled = label_affordances(result.affordances, world.kinematics, q_current=q_now)
    feasible = [a for a in labelled if a.labels is not None and a.labels.feasible]
    assert feasible, [a.labels for a in labelled]
    best = max(feasible, key=lambda a: a.score)
    assert best.labels is not None and best.labels.arm is not None
    arm = best.labels.arm
    phases: list[Phase] = []
    hang: list[float] = []  # ground truth: the pipe's lowest point under the TCP, transport on

    def on_phase(phase: Phase) -> None:
        phases.append(phase)
        if phase == Phase.TRANSPORT:
            tcp_z = robot.tcp_pose(arm).translation[2]
            hang.append(tcp_z - _lowest_point(cell, world.pipe_geoms))

    q_initial = robot.arm_joint_positions(arm)
    wall0 = time.perf_counter()
    seg = result.segmentation
    assert seg is not None
    report = world.executor.execute(
        best,
        arm,
        target_box=cell.target_box,
        on_phase=on_phase,
        obstacles=SeenObstacles(seg.cloud.points, seg.labels),
    )
    wall = time.perf_counter() - wall0
    print(f"\npick-and-place: {report.duration_s:.2f} s simulated, {wall:.2f} s wall")
    assert report.placed and report.reason is None, report.detail
    assert phases == [
        Phase.PRE_POSE,
        Phase.APPROACH,
        Phase.CLOSE,
        Phase.LIFT,
        Phase.TRANSPORT,
        Phase.RELEASE,
        Phase.RETURN,
    ]
    robot.wait(1.0)  # let the pipe come to rest
    _, in_source, in_target = world.pipe_state()
    assert in_target and not in_source
    assert report.returned
    assert np.max(np.abs(robot.arm_joint_positions(arm) - q_initial)) < 0.02
    assert robot.hand_closure(arm) < 0.1
    assert 8.0 < report.duration_s < 20.0
    assert cell.warnings() == {}
    # The camera's look after the lift measured how far the pipe hangs below the hand.
    assert report.held_reach is not None, [e for e in report.events if e.kind == "held"]
    assert report.held_reach[0] == pytest.approx(hang[0], abs=0.015)


def _lowest_point(cell: Cell, geoms: np.ndarray) -> float:
    """Ground truth: the lowest corner of the (box) collision geoms flagged in ``geoms``, m."""
    m, d = cell.model, cell.data
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    low = np.inf
    for g in np.flatnonzero(geoms):
        corners = d.geom_xpos[g] + (signs * m.geom_size[g]) @ d.geom_xmat[g].reshape(3, 3).T
        low = min(low, float(corners[:, 2].min()))
    return low


def test_held_extent_measures_what_hangs_below_and_sticks_out_beside_the_hand() -> None:
    """A rod hanging 0.2 m below the TCP and a plate sticking 0.15 m out sideways are measured
    from their points."""
    tcp = np.array([0.6, 0.1, 1.3])
    rng = np.random.default_rng(0)
    rod = tcp + np.c_[rng.normal(0, 0.01, (300, 2)), -rng.uniform(0.02, 0.2, 300)]
    below, beside = held_extent(rod, tcp)
    assert below == pytest.approx(0.2, abs=0.005)
    assert beside == pytest.approx(0.03, abs=0.015)
    plate = tcp + np.c_[rng.uniform(0, 0.15, 300), rng.uniform(-0.05, 0.05, 300), np.zeros(300)]
    below, beside = held_extent(plate, tcp)
    assert below == pytest.approx(0.0, abs=1e-9)
    assert beside == pytest.approx(np.hypot(0.15, 0.05), abs=0.01)


@dataclass
class Approach:
    """What the approach did, seen from outside (ground truth and the wrist sensor)."""

    first_contact: np.ndarray | None = None  # TCP at the first true contact of hand or arm
    touched: str | None = None  # what it touched first
    end: np.ndarray | None = None  # TCP when CLOSE began
    max_force_change: float = 0.0  # N, wrist force change from the start of the approach


def _run_watching_contact(
    world: World, grasp: GraspAffordance, executor: GraspExecutor
) -> tuple[ExecutionReport, Approach]:
    """Execute, recording what happened during the approach."""
    robot = world.robot
    probe = world.first_contact_of_hand()
    seen = Approach()
    state: dict[str, object] = {"phase": None, "f0": None}

    def on_tick(r: SimRobot) -> None:
        if state["phase"] != Phase.APPROACH:
            return
        f = r.wrist_wrench(ARM)[:3]
        if state["f0"] is None:
            state["f0"] = f
        change = float(np.linalg.norm(f - state["f0"]))  # type: ignore[operator]
        seen.max_force_change = max(seen.max_force_change, change)
        if seen.first_contact is None:
            what = probe()
            if what is not None:
                seen.first_contact, seen.touched = r.tcp_pose(ARM).translation.copy(), what

    def on_phase(phase: Phase) -> None:
        state["phase"] = phase
        if phase == Phase.CLOSE:
            seen.end = robot.tcp_pose(ARM).translation.copy()

    remove = robot.add_tick_callback(on_tick)
    try:
        report = executor.execute(grasp, ARM, target_box=world.cell.target_box, on_phase=on_phase)
    finally:
        remove()
    return report, seen


def test_guarded_approach_stops_within_5mm_of_touching_the_object(world: World) -> None:
    """Descending onto the pipe, the hand stops within 5 mm of its first (true) contact."""
    world.restore()
    report, seen = _run_watching_contact(world, world.grasp, world.executor)
    assert report.contact, "the wrist F/T sensor should have felt the pipe"
    assert seen.first_contact is not None and seen.end is not None
    assert "obj/pipe" in str(seen.touched)
    travel = float(np.linalg.norm(seen.end - seen.first_contact))
    assert travel <= 0.005, f"stopped {travel * 1000:.1f} mm after the first contact"
    assert report.placed, report.detail


def _low_grasp_over_an_empty_box(world: World) -> GraspAffordance:
    """The world restored, its pipe moved to the target box, and the pipe's grasp turned into
    one 1 cm over the emptied source box's floor."""
    world.restore()
    _lay_pipe(world.cell, world.cell.target_box.center[:2], target=True)
    floor = world.cell.source_box.floor_z
    T = world.grasp.T_robot_grasp
    return world.grasp.with_(
        T_robot_grasp=SE3.from_rotation_and_translation(T.rotation(), [*PIPE_XY, floor + 0.01])
    )


def test_guarded_approach_stops_on_the_box_floor_and_then_misses(world: World) -> None:
    """With the source box emptied, a grasp 1 cm over its floor, aiming 2 cm into it, touches
    the floor and stops within 5 mm of that first contact (by force, or where the self-model
    says the arm would hit the box), pressing with less than 20 N; the hand closes on nothing
    and the robot reports "missed"."""
    grasp = _low_grasp_over_an_empty_box(world)
    executor = GraspExecutor(
        world.robot,
        world.kinematics,
        config=ExecutorConfig(floor_clearance=-0.02, close_height=None),
    )
    q_initial = world.robot.arm_joint_positions(ARM)
    report, seen = _run_watching_contact(world, grasp, executor)
    assert seen.first_contact is not None and seen.end is not None, "never touched the floor"
    assert "source_box/floor" in str(seen.touched), seen.touched
    travel = float(np.linalg.norm(seen.end - seen.first_contact))
    assert travel <= 0.005, f"stopped {travel * 1000:.1f} mm after touching the floor"
    assert seen.max_force_change < 20.0, f"pressed with {seen.max_force_change:.1f} N"
    assert report.reason == "missed" and report.phase_reached == Phase.LIFT
    assert not report.aborted and report.outcome_hint == "failed"
    _assert_recovered(world, report, q_initial)


def test_a_grasp_low_over_the_floor_closes_with_the_tcp_close_height_up(world: World) -> None:
    """With the source box emptied, a grasp 1 cm over its floor: the approach ends with the
    TCP ``close_height`` (4 cm) over the floor, within 5 mm, touching nothing, so that the
    closing fingers sweep along the floor; the hand then closes on nothing ("missed")."""
    grasp = _low_grasp_over_an_empty_box(world)
    floor = world.cell.source_box.floor_z
    q_initial = world.robot.arm_joint_positions(ARM)
    report, seen = _run_watching_contact(world, grasp, world.executor)
    assert world.executor.config.close_height == pytest.approx(0.04)
    assert seen.end is not None
    assert seen.first_contact is None, f"touched {seen.touched}"
    assert abs(seen.end[2] - (floor + 0.04)) <= 0.005, f"closed {seen.end[2] - floor:.3f} m up"
    assert report.reason == "missed"
    _assert_recovered(world, report, q_initial)


ABORTS = [
    (Phase.PRE_POSE, 1.0),
    (Phase.APPROACH, 1.0),
    (Phase.CLOSE, 0.3),
    (Phase.LIFT, 0.5),
    (Phase.TRANSPORT, 1.0),
]


@pytest.mark.parametrize(("phase", "after"), ABORTS, ids=[str(p) for p, _ in ABORTS])
def test_abort_in_each_phase_opens_the_hand_and_returns_to_the_initial_pose(
    world: World, phase: Phase, after: float
) -> None:
    """An abort ``after`` s into ``phase`` is reported with that phase; the hand ends open,
    the arm at its initial joint positions, the pipe out of the hand."""
    world.restore()
    robot = world.robot
    trigger = {"t": np.inf}

    def on_phase(p: Phase) -> None:
        if p == phase:
            trigger["t"] = robot.time() + after

    q_initial = robot.arm_joint_positions(ARM)
    q_initial_other = robot.arm_joint_positions(OTHER)
    report = world.executor.execute(
        world.grasp,
        ARM,
        target_box=world.cell.target_box,
        abort=lambda: robot.time() >= trigger["t"],
        on_phase=on_phase,
    )
    assert report.aborted and report.reason == "aborted" and report.outcome_hint == "aborted"
    assert report.phase_reached == phase
    kinds = [e.kind for e in report.events]
    assert "abort" in kinds and kinds[-1] == "returned"
    robot.wait(0.5)
    _assert_recovered(world, report, q_initial, q_initial_other)


def test_an_unreachable_grasp_fails_before_the_arm_moves(world: World) -> None:
    """A grasp 1.5 m away is "unreachable" in PRE_POSE; the arm stays where it was."""
    world.restore()
    robot = world.robot
    T = SE3.from_rotation_and_translation(world.grasp.T_robot_grasp.rotation(), [2.1, 0.0, 1.0])
    q_initial = robot.arm_joint_positions(ARM)
    tcp_initial = robot.tcp_pose(ARM).translation
    report = world.executor.execute(
        world.grasp.with_(T_robot_grasp=T), ARM, target_box=world.cell.target_box
    )
    assert report.reason == "unreachable" and report.phase_reached == Phase.PRE_POSE
    assert not report.aborted and "reach" in (report.detail or "")
    assert np.max(np.abs(robot.arm_joint_positions(ARM) - q_initial)) < 0.02
    assert np.linalg.norm(robot.tcp_pose(ARM).translation - tcp_initial) < 0.005


def test_a_pipe_against_a_wall_is_pulled_away_from_it(world: World) -> None:
    """Head-camera frames -> segmentation -> pull affordance -> plan -> pull: the pipe lying
    against the box's right wall ends at least 2 cm further from it (it rolls under the palm:
    its centre moves at most half as far as the palm), the hand open and the arm
    back home (the pipe is not grasped, only dragged by the pressed palm)."""
    from affordgrasp.affordances import pull_affordances
    from affordgrasp.execution import plan_pull

    world.restore()
    robot, cell = world.robot, world.cell
    wall_y = cell.source_box.center[1] - cell.source_box.size[1] / 2
    _lay_pipe(cell, (0.76, wall_y + PIPE_RADIUS + 0.01))
    q0 = robot.arm_joint_positions(ARM)
    frames = [robot.capture() for _ in range(5)]
    pipeline = Pipeline(SceneSpec(frames[0].T_robot_camera, cell.source_box, frames[0].intrinsics))
    for frame in frames:
        result = pipeline.process(frame.cloud_camera)
    assert result.segmentation is not None
    pulls = pull_affordances(result.segmentation, cell.source_box)
    assert pulls, "the pipe lies against the wall: it should get a pull"
    plan = None
    for pull in pulls:  # as the episode does: the first one an arm can do
        assert pull.direction[1] > 0.99 and pull.wall_distance < 0.04
        for arm in (ARM, OTHER):
            plan = plan_pull(world.kinematics, pull, arm, q_current=robot.arm_joint_positions(arm))
            if plan is not None:
                break
        if plan is not None:
            break
    assert plan is not None and plan.arm == ARM, pulls
    before, _, _ = world.pipe_state()
    report = world.executor.pull(plan)
    after, in_box, _ = world.pipe_state()
    assert report.outcome_hint == "pulled", report.detail
    assert [e.phase for e in report.events if e.kind == "phase"] == [
        Phase.PRE_POSE,
        Phase.APPROACH,
        Phase.DRAG,
        Phase.RETURN,
    ]
    assert in_box and after[1] - before[1] > 0.02, after - before
    assert robot.hand_closure(ARM) < 0.1
    assert np.max(np.abs(robot.arm_joint_positions(ARM) - q0)) < 0.02


def test_a_pipe_against_the_near_wall_is_raked_away_by_the_fingertips(world: World) -> None:
    """A pipe lying along the wall nearest the robot, 1 cm from it: the fingertips, pointing at
    the wall with the wrist raised behind them, press on its top and drag it at least 2 cm
    away from the wall; the hand open and the arm back home after."""
    from affordgrasp.affordances import pull_affordances
    from affordgrasp.execution import plan_pull

    world.restore()
    robot, cell = world.robot, world.cell
    box = cell.source_box
    near_x = box.center[0] - box.size[0] / 2
    _lay_pipe(cell, (near_x + PIPE_RADIUS + 0.01, 0.05), along="y")
    q0 = robot.arm_joint_positions(ARM)
    frames = [robot.capture() for _ in range(5)]
    pipeline = Pipeline(SceneSpec(frames[0].T_robot_camera, box, frames[0].intrinsics))
    for frame in frames:
        result = pipeline.process(frame.cloud_camera)
    assert result.segmentation is not None
    pulls = pull_affordances(result.segmentation, box)
    assert all(p.direction[0] > 0.99 for p in pulls), pulls
    tips = [p for p in pulls if p.tool == "fingertips"]
    assert tips, pulls
    plan = plan_pull(world.kinematics, tips[0], ARM, q_current=robot.arm_joint_positions(ARM))
    assert plan is not None
    T_press = plan.press.T_robot_tcp_grasp
    assert T_press.rotation()[0, 0] < -0.5, "the fingers point at the near wall (-x)"
    assert T_press.rotation()[2, 0] < -0.4, "the fingertips lower than the wrist"
    before, _, _ = world.pipe_state()
    report = world.executor.pull(plan)
    after, in_box, _ = world.pipe_state()
    assert report.outcome_hint == "pulled", report.detail
    assert in_box and after[0] - before[0] > 0.02, after - before
    assert robot.hand_closure(ARM) < 0.1
    assert np.max(np.abs(robot.arm_joint_positions(ARM) - q0)) < 0.02


def _rake_peak_force(world: World, press_force: float) -> float:
    """The largest wrist force, N, while the fingertips rake a pipe lying 1 cm from the near
    wall with ``ExecutorConfig(press_force=press_force)``; the rake must succeed."""
    from affordgrasp.affordances import pull_affordances
    from affordgrasp.execution import plan_pull

    box = world.cell.source_box
    world.restore()
    robot = world.robot
    _lay_pipe(world.cell, (box.center[0] - box.size[0] / 2 + PIPE_RADIUS + 0.01, 0.05), along="y")
    frames = [robot.capture() for _ in range(3)]
    pipeline = Pipeline(SceneSpec(frames[0].T_robot_camera, box, frames[0].intrinsics))
    for frame in frames:
        result = pipeline.process(frame.cloud_camera)
    assert result.segmentation is not None
    tips = [p for p in pull_affordances(result.segmentation, box) if p.tool == "fingertips"]
    plan = plan_pull(world.kinematics, tips[0], ARM, q_current=robot.arm_joint_positions(ARM))
    assert plan is not None
    executor = GraspExecutor(
        robot, world.kinematics, config=ExecutorConfig(press_force=press_force)
    )
    phase = {"now": Phase.PRE_POSE}
    peak = [0.0]

    def watch() -> bool:
        if phase["now"] == Phase.DRAG:
            peak[0] = max(peak[0], float(np.linalg.norm(robot.wrist_wrench(ARM)[:3])))
        return False

    report = executor.pull(plan, abort=watch, on_phase=lambda p: phase.update(now=p))
    assert report.outcome_hint == "pulled", report.detail
    return peak[0]


def test_a_pull_presses_only_as_hard_as_press_force(world: World) -> None:
    """The fingertip rake of a pipe against the near wall, once pressing until the wrist force
    has grown by 20 N, once as deep as ``press_depth`` goes: the wrist force during the drag
    stays near 20 N in the first and runs past 60 N in the second (on a heavier object the
    arm stalls so, at over 100 N, and drags nothing)."""
    limited, unlimited = _rake_peak_force(world, 20.0), _rake_peak_force(world, 1e6)
    assert limited < 30.0 and unlimited > 60.0, (limited, unlimited)


def test_an_object_unseen_after_the_lift_is_planned_for_as_it_lay_in_the_box() -> None:
    """A 40 cm pipe lying in the box, grasped from above at its middle, and another object
    beside it: before the lift the executor allows for the pipe swinging down by half its
    length (``held_reach``); as it lay, rigid in the hand, it hangs only its diameter and a
    margin below the TCP, and its points ride in the TCP frame."""
    from affordgrasp.execution._held import HELD_MARGIN, held_as_it_lay, held_reach

    rng = np.random.default_rng(3)
    floor = 0.80
    pipe = np.c_[
        rng.uniform(0.45, 0.85, 800), rng.normal(0.0, 0.01, 800), floor + rng.uniform(0, 0.05, 800)
    ]
    other = np.c_[
        rng.uniform(0.5, 0.6, 200), rng.uniform(0.2, 0.3, 200), floor + rng.uniform(0, 0.1, 200)
    ]
    obstacles = SeenObstacles(np.vstack([pipe, other]), np.r_[np.zeros(800), np.ones(200)])
    centre = np.array([0.65, 0.0, floor + 0.04])
    T = grasp_frame(centre, np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0]))
    a = GraspAffordance(T, width=0.05, segment=0)
    T_closed = SE3.from_rotation_and_translation(
        a.T_robot_grasp.rotation(), [0.65, 0.0, floor + 0.04]
    )
    assert held_reach(a, obstacles, max_hang=0.35) > 0.19
    held = held_as_it_lay(a, obstacles, T_closed)
    assert held is not None and held.seen is None
    assert held.hang == pytest.approx(0.04 + HELD_MARGIN, abs=0.005)
    assert held.side == pytest.approx(0.20 + HELD_MARGIN, abs=0.01)
    assert held.points_tcp is not None and len(held.points_tcp) <= 800
    back = T_closed.apply(held.points_tcp)
    assert np.all(np.abs(back[:, 1]) < 0.05), "only the pipe's points"
    assert held_as_it_lay(a, None, T_closed) is None


def test_held_points_are_the_object_seen_clear_of_the_rim() -> None:
    """held_points keeps the lifted object's points (near the hand, above the rim) and refuses
    an object seen reaching down to the rim, a few stray points and points far from the hand."""
    tcp = np.array([0.6, 0.1, 1.3])
    rng = np.random.default_rng(5)
    rod = tcp + np.c_[rng.normal(0, 0.01, (300, 2)), -rng.uniform(0.02, 0.2, 300)]
    pile = np.c_[rng.uniform(0.4, 0.8, (500, 2)), rng.uniform(0.8, 1.02, 500)]
    got = held_points(np.vstack([pile, rod]), tcp, rim_z=1.02)
    assert got is not None and len(got) == len(rod)
    assert held_points(np.vstack([pile, rod - np.array([0, 0, 0.08])]), tcp, rim_z=1.02) is None
    assert held_points(rod[:10], tcp, rim_z=1.02) is None  # a few stray points
    assert held_points(rod + np.array([0.5, 0.0, 0.0]), tcp, rim_z=1.02) is None  # too far


def test_wall_crossing_flags_points_in_a_wall_and_nowhere_else() -> None:
    """Points inside the box's inner volume, above its rim or beside it over the table are
    free; points in a side wall's slab below the rim (or within the margin of it) are not."""
    box = BoxSpec(center=(0.66, 0.0, 0.91), size=(0.56, 0.76, 0.22))
    wall, margin = 0.01, 0.02
    half = np.array(box.size) / 2
    c = np.array(box.center)
    offsets = np.array(
        [
            [0.0, 0.0, 0.0],  # inside
            [half[0] - 0.05, 0.0, 0.05],  # inside, 5 cm from the far wall
            [half[0] + wall / 2, 0.0, 0.0],  # in the far wall
            [0.0, -half[1] - 0.005, 0.1],  # in the right wall, just below the rim
            [half[0] - 0.01, 0.0, 0.0],  # 1 cm from the wall: within the margin
            [half[0] + wall / 2, 0.0, half[2] + 0.03],  # over the wall, 3 cm above the rim
            [half[0] + wall + 0.04, 0.0, -0.05],  # beside the box, over the table
        ]
    )
    points = c + offsets
    np.testing.assert_array_equal(
        wall_crossing(box, points, wall=wall, margin=margin),
        [False, False, True, True, True, False, False],
    )


def test_a_grasp_beside_the_near_wall_is_taken_rolled_and_lifts_the_pipe(world: World) -> None:
    """A pipe lying with one end against the wall nearest the robot, grasped 5 cm from that
    wall, closing along it: the level hand's wrist would cross the wall, so the labels roll the
    hand thumb side down, and the executor places the pipe with that grasp."""
    from affordgrasp.execution._feasibility import plan_grasp

    world.restore()
    cell, robot = world.cell, world.robot
    back_x = cell.source_box.center[0] - cell.source_box.size[0] / 2
    _lay_pipe(cell, (back_x + 0.09, -0.10))  # 16 cm long: its end 1 cm from the wall
    state = cell.object_states()[0]
    T = grasp_frame(
        np.array([back_x + 0.05, state.com[1], state.aabb_max[2] - 0.01]),
        np.array([0.0, 0.0, -1.0]),
        np.array([0.0, 1.0, 0.0]),
    )
    grasp = GraspAffordance(T, width=2 * PIPE_RADIUS + 0.01)
    q_now = {arm: robot.arm_joint_positions(arm) for arm in robot.arms}
    for arm in robot.arms:
        level = plan_grasp(world.kinematics, T, arm, q_current=q_now[arm], rolls_deg=())
        assert not level.feasible and "wall_back" in (level.reason or ""), level.reason
    (labelled,) = label_affordances(
        [grasp], world.kinematics, q_current=q_now, target_box=cell.target_box
    )
    labels = labelled.labels
    assert labels is not None and labels.feasible and labels.arm is not None, labels
    assert labels.roll_deg is not None and labels.roll_deg > 0
    report = world.executor.execute(labelled, labels.arm, target_box=cell.target_box)
    assert report.placed, report.detail
    _, in_source, in_target = world.pipe_state()
    assert in_target and not in_source


def test_a_grasp_whose_forearm_meets_the_near_wall_is_taken_turned_and_lifts_the_pipe(
    world: World,
) -> None:
    """A pipe lying across the robot's view 14 cm from the wall nearest the robot, right of the
    box's middle, grasped across it, so the closing direction points at that wall: the
    forearm, which lies along it, would go through the wall for either arm at every tilt and
    roll. Turned about the vertical the hand crosses the pipe at an angle, and the executor
    places the pipe with that grasp (the camera sees the pipe, as in an episode): the closing
    fingers turn it square to them."""
    from affordgrasp.execution._feasibility import plan_grasp

    world.restore()
    cell, robot = world.cell, world.robot
    back_x = cell.source_box.center[0] - cell.source_box.size[0] / 2
    _lay_pipe(cell, (back_x + 0.14, -0.10), along="y")
    state = cell.object_states()[0]
    frames = [robot.capture() for _ in range(5)]
    pipeline = Pipeline(SceneSpec(frames[0].T_robot_camera, cell.source_box, frames[0].intrinsics))
    for frame in frames:
        seg = pipeline.process(frame.cloud_camera).segmentation
    assert seg is not None
    seen = SeenObstacles(seg.cloud.points, seg.labels)
    pipe_segment = int(seg.labels[np.argmin(np.linalg.norm(seg.cloud.points - state.com, axis=1))])
    T = grasp_frame(
        np.array([state.com[0], state.com[1], state.aabb_max[2] - 0.01]),
        np.array([0.0, 0.0, -1.0]),
        np.array([1.0, 0.0, 0.0]),
    )
    grasp = GraspAffordance(T, width=2 * PIPE_RADIUS + 0.01, segment=pipe_segment)
    q_now = {arm: robot.arm_joint_positions(arm) for arm in robot.arms}
    for arm in robot.arms:
        square = plan_grasp(world.kinematics, T, arm, q_current=q_now[arm], yaws_deg=())
        assert not square.feasible and "wall_back" in (square.reason or ""), square.reason
    (labelled,) = label_affordances(
        [grasp], world.kinematics, q_current=q_now, target_box=cell.target_box, obstacles=seen
    )
    labels = labelled.labels
    assert labels is not None and labels.feasible and labels.arm is not None, labels
    assert abs(labels.yaw_deg) >= 30.0
    report = world.executor.execute(
        labelled, labels.arm, target_box=cell.target_box, obstacles=seen
    )
    assert report.placed, report.detail
    _, in_source, in_target = world.pipe_state()
    assert in_target and not in_source


def test_the_joint_transport_turns_the_hand_when_no_via_pose_keeps_the_release_orientation() -> (
    None
):
    """A state recorded in an episode (seed 11, `clearance`): the right arm lifted an object
    with a tilted, flipped grasp; it hangs 8 cm below and 21 cm beside the hand, its seen
    points carried with the TCP. No VMP path was reachable, nor a via pose over the rims with
    the release orientation: with only that via the transport is "unreachable". Turning the
    hand top-down at another heading on the way gets it over the rims with the held points
    clear of every wall, down to the release pose."""
    from affordgrasp.execution._held import HeldObject, held_clash
    from affordgrasp.execution._motion import ArmState, MotionPlanner, placing_demonstration
    from affordgrasp.execution._report import PhaseFailure
    from affordgrasp.execution._vmp import VMP

    rec = np.load(Path(__file__).parent / "data" / "transport_seed11.npz")
    boxes = {
        name: BoxSpec(center=tuple(rec[name][:3]), size=tuple(rec[name][3:]))
        for name in ("source", "target")
    }
    kin = ArmKinematics(boxes)
    planner = MotionPlanner(kin, ExecutorConfig(), VMP().fit(placing_demonstration()))
    held = HeldObject(
        hang=float(rec["hang"]), side=float(rec["side"]), points_tcp=rec["points_tcp"]
    )
    state = ArmState("right", rec["q_other"], True, float(rec["tolerance"]), held)
    T_now, T_place = SE3(rec["T_now"]), SE3(rec["T_place"])

    def transport() -> list:
        return planner.held_joint_transport(
            rec["q_now"], T_now, T_place, rec["q_place"], boxes["target"], state
        )

    first = planner._vias
    planner._vias = lambda a, b, s: itertools.islice(first(a, b, s), 1)  # type: ignore[method-assign]
    with pytest.raises(PhaseFailure, match="no IK solution") as refused:
        transport()
    assert refused.value.code == "unreachable"
    del planner._vias
    trajs = transport()
    q_path = np.concatenate([t.q for t in trajs])
    assert held_clash(kin, "right", q_path, held) is None
    np.testing.assert_allclose(q_path[-1], rec["q_place"], atol=1e-3)
    reached = kin.fk("right", q_path[-1]).translation
    np.testing.assert_allclose(reached, T_place.translation, atol=0.005)


def test_a_carry_that_bumps_an_unknown_bar_goes_up_and_places_the_pipe() -> None:
    """A bar the robot is not told about (``CellConfig.obstacles``) lies across the way from
    the source box to the target box, at the height the held pipe passes: the carry bumps it,
    rises, is planned again from there and places the pipe, instead of opening the hand where
    the bump happened."""
    bar = BoxSpec(center=(0.51, -0.45, 1.08), size=(0.30, 0.03, 0.03))
    cell = Cell([_pipe()], config=CellConfig(robot=True, obstacles=(bar,)))
    cell.drop_objects(np.random.default_rng(0))
    _lay_pipe(cell, PIPE_XY)
    robot = SimRobot(cell, camera_noise_seed=1)
    kinematics = ArmKinematics({"source_box": cell.source_box, "target_box": cell.target_box})
    state = cell.object_states()[0]
    T = grasp_frame(
        np.array([state.com[0], state.com[1], float(state.aabb_max[2]) - 0.01]),
        np.array([0.0, 0.0, -1.0]),
        np.array([0.0, 1.0, 0.0]),
    )
    report = GraspExecutor(robot, kinematics).execute(
        GraspAffordance(T, width=2 * PIPE_RADIUS + 0.01), ARM, target_box=cell.target_box
    )
    bumps = [e for e in report.events if e.phase == Phase.TRANSPORT and e.kind == "replanned"]
    assert any("wrist force changed" in e.detail and "planned again" in e.detail for e in bumps)
    assert report.placed and report.reason is None, report.detail
    assert cell.object_states()[0].in_target
