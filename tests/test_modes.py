"""The operational modes through the robot loop: manual lines, semi-autonomous ids, clears,
switches and aborts sent by an operator, in the simulated cell."""

from __future__ import annotations

import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from affordgrasp.execution import ArmKinematics
from affordgrasp.execution._config import Phase
from affordgrasp.experiments import EpisodeConfig, run_episode
from affordgrasp.experiments._operators import ScriptedOperator
from affordgrasp.loop import (
    Choose,
    Clear,
    Decision,
    Finish,
    GraspAction,
    LoopConfig,
    LoopEvent,
    NoAction,
    Offer,
    PullAction,
    RobotLoop,
    Stop,
    SwitchMode,
)
from affordgrasp.sim.cell import CellConfig, build_scene
from affordgrasp.sim.objects import load_object
from affordgrasp.sim.sim_robot import SimRobot

pytestmark = pytest.mark.sim


@dataclass
class Cell1:
    """A settled cell with the bar in the box, and its state to go back to."""

    cell: Any
    snapshot: np.ndarray

    def restore(self) -> SimRobot:
        """Back to the settled scene (test set-up, not robot action); a fresh robot on it."""
        m, d = self.cell.model, self.cell.data
        mujoco.mj_setState(m, d, self.snapshot, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(m, d)
        return SimRobot(self.cell, camera_noise_seed=3)


@pytest.fixture(scope="module")
def one_bar(bar: str) -> Cell1:
    spec = load_object(bar).renamed("user0_bar")
    cell, _ = build_scene([spec], seed=np.random.default_rng(3), config=CellConfig(robot=True))
    m = cell.model
    snapshot = np.zeros(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(m, cell.data, snapshot, mujoco.mjtState.mjSTATE_INTEGRATION)
    return Cell1(cell, snapshot)


@dataclass
class Scripted:
    """A test operator: answers each decision with the next of ``script`` (a decision, or a
    function of the offer giving one), then stops; aborts once ``abort_in`` has been entered
    and ``after`` s have passed; keeps what it was shown and told."""

    script: list[Any]
    robot: SimRobot | None = None
    abort_in: str | None = None
    after: float = 0.0
    offers: list[Offer] = field(default_factory=list)
    events: list[LoopEvent] = field(default_factory=list)
    _trigger: float = np.inf

    def decide(self, offer: Offer) -> Decision:
        self.offers.append(offer)
        if not self.script:
            return Stop("the script is done")
        step = self.script.pop(0)
        return step(offer) if callable(step) else step

    def interrupt(self, offer: Offer) -> SwitchMode | Stop | None:
        self.offers.append(offer)
        return None

    def should_abort(self) -> bool:
        return self.robot is not None and self.robot.time() >= self._trigger

    def notify(self, event: LoopEvent) -> None:
        self.events.append(event)
        if event.kind == "phase" and event.detail == self.abort_in and self.robot is not None:
            self._trigger = min(self._trigger, self.robot.time() + self.after)


def _green(offer: Offer) -> list[Any]:
    return [a for a in offer.affordances if a.labels is not None and a.labels.feasible]


def _loop(world: Cell1, robot: SimRobot, operator: Any, mode: str) -> RobotLoop:
    cell = world.cell
    boxes = {"source": cell.source_box, "target": cell.target_box}
    return RobotLoop(
        robot,
        ArmKinematics(boxes),
        boxes,
        operator=operator,
        mode=mode,
        config=LoopConfig(),
        seed=3,
    )


def test_semi_autonomous_executes_exactly_the_chosen_id(one_bar: Cell1) -> None:
    """The operator picks the last green affordance of the offer (not the policy's pick): the
    loop executes that one, with the arm its labels name, and logs the choice."""
    robot = one_bar.restore()
    picked: list[Any] = []

    def last_green(offer: Offer) -> Decision:
        green = _green(offer)
        assert len(green) >= 2, "the bar should get several green affordances"
        picked.append(green[-1])
        return Choose(green[-1].id)

    op = Scripted([last_green], robot=robot)
    loop = _loop(one_bar, robot, op, "semi-autonomous")
    action = loop.decide(loop.look())
    assert isinstance(action, GraspAction) and action.by == "operator"
    assert action.affordance is picked[0]
    assert action.arm == picked[0].labels.arm
    outcome = loop.act(action)
    assert not isinstance(outcome, dict) and outcome.outcome == "placed"
    assert [(e.kind, e.outcome) for e in loop.events if e.kind in ("choose", "execution")] == [
        ("choose", None),
        ("execution", "placed"),  # the operator's log reads the outcome, not the wording
    ]
    assert f"affordance {picked[0].id}" in next(e.detail for e in loop.events if e.kind == "choose")
    assert one_bar.cell.object_states()[0].in_target


def test_an_unknown_or_stale_id_is_refused_and_nothing_moves(one_bar: Cell1) -> None:
    """An id never offered and an id of an earlier look are each refused with a message that
    says which, and the operator is asked again on the same look; the arms and hands do not
    move."""
    robot = one_bar.restore()
    op = Scripted([], robot=robot)
    loop = _loop(one_bar, robot, op, "semi-autonomous")
    first = loop.look()
    old = first.affordances[0].id
    q0 = {arm: robot.arm_joint_positions(arm) for arm in robot.arms}
    second = loop.look()
    assert all(a.id > old for a in second.affordances), "ids are new at every look"
    # A refused decision is asked again on the same look, three times in all.
    op.script = [Choose(10_000), Choose(old), Choose(-3), Stop()]
    action = loop.decide(second)
    assert isinstance(action, NoAction) and action.refused
    assert len(op.offers) == 3 and all(o is second for o in op.offers)
    refusals = [e.detail for e in loop.events if e.kind == "refused"]
    assert "no affordance has id 10000" in refusals[0]
    assert f"affordance {old} is stale" in refusals[1]
    assert "no affordance has id -3" in refusals[2]
    for arm in robot.arms:
        assert np.max(np.abs(robot.arm_joint_positions(arm) - q0[arm])) < 1e-3
        assert robot.hand_closure(arm) < 0.1
    assert loop.executions == 0


def test_clearing_waits_for_a_fresh_look(one_bar: Cell1) -> None:
    """After "clear" nothing is executed: the next offer comes from frames taken after the
    clear, with new ids, and an id from before the clear is refused as stale."""
    robot = one_bar.restore()
    op = Scripted([Clear()], robot=robot)
    loop = _loop(one_bar, robot, op, "semi-autonomous")
    before = loop.look()
    assert isinstance(loop.decide(before), NoAction)
    t_clear = robot.time()
    op.script = [Choose(before.affordances[0].id)]
    after = loop.look()
    assert after.frame.stamp > t_clear
    assert {a.id for a in after.affordances}.isdisjoint(a.id for a in before.affordances)
    assert len(after.affordances) > 0
    assert isinstance(loop.decide(after), Finish)  # refused, asked again: the script stops
    assert "stale" in next(e for e in loop.events if e.kind == "refused").detail
    assert loop.executions == 0


def test_manual_mode_executes_the_grasp_from_a_line_over_a_known_object_and_lifts_it(
    one_bar: Cell1,
) -> None:
    """The scripted operator draws a line along the bar on the camera image (no pixel noise):
    the points under it give a grasp, executed without labels, and the bar is lifted and
    placed in the target box."""
    robot = one_bar.restore()
    op = ScriptedOperator(one_bar.cell, seed=0, pixel_noise=0.0)
    loop = _loop(one_bar, robot, op, "manual")
    offer = loop.look()
    assert all(a.labels is None for a in offer.affordances), "manual mode labels nothing"
    action = loop.decide(offer)
    assert isinstance(action, GraspAction) and action.by == "line" and action.mode == "manual"
    assert action.affordance.source == "manual" and action.affordance.labels is None
    state = one_bar.cell.object_states()[0]
    assert np.linalg.norm(action.affordance.position[:2] - state.com[:2]) < 0.08
    outcome = loop.act(action)
    assert not isinstance(outcome, dict)
    assert outcome.outcome == "placed", outcome.detail
    assert outcome.phase_reached == "return"
    assert one_bar.cell.object_states()[0].in_target


ABORTS = [
    (Phase.PRE_POSE, 1.0),
    (Phase.APPROACH, 0.5),
    (Phase.CLOSE, 0.3),
    (Phase.LIFT, 0.5),
    (Phase.TRANSPORT, 1.0),
]


@pytest.mark.parametrize(("phase", "after"), ABORTS, ids=[str(p) for p, _ in ABORTS])
def test_an_abort_sent_through_the_operator_in_each_phase_leaves_the_hand_open_and_the_arm_home(
    one_bar: Cell1, phase: Phase, after: float
) -> None:
    """The operator chooses a green grasp and aborts ``after`` s into ``phase``: the loop logs
    the abort, the hand ends open, both arms where they started and the bar out of the hand."""
    robot = one_bar.restore()
    op = Scripted(
        [lambda o: Choose(_green(o)[0].id)], robot=robot, abort_in=str(phase), after=after
    )
    loop = _loop(one_bar, robot, op, "semi-autonomous")
    q0 = {arm: robot.arm_joint_positions(arm) for arm in robot.arms}
    action = loop.decide(loop.look())
    assert isinstance(action, GraspAction)
    outcome = loop.act(action)
    assert not isinstance(outcome, dict)
    assert outcome.outcome == "aborted" and outcome.phase_reached == str(phase)
    assert any(e.kind == "abort" and str(phase) in e.detail for e in loop.events)
    robot.wait(0.5)
    for arm in robot.arms:
        assert robot.hand_closure(arm) < 0.1, f"the {arm} hand should be open"
        error = np.max(np.abs(robot.arm_joint_positions(arm) - q0[arm]))
        assert error < 0.02, f"the {arm} arm is {error:.3f} rad from where it started"
    com = one_bar.cell.object_states()[0].com
    assert np.linalg.norm(com - robot.tcp_pose(action.arm).translation) > 0.15


def test_a_mode_switch_in_the_middle_of_an_episode_is_recorded(bar: str) -> None:
    """Two bars: the operator chooses the first grasp in the semi-autonomous mode, then
    switches to autonomous; each grasp record carries its mode, and the log has the choice
    and the switch, in order, with their times."""

    def operator(cell: Any, seed: int) -> Scripted:
        return Scripted(
            [lambda o: Choose(_green(o)[0].id), SwitchMode("autonomous")],
        )

    result = run_episode(
        seed=4,
        mode="semi-autonomous",
        objects=[bar, bar],
        config=EpisodeConfig(n_objects=2),
        operator=operator,
    ).to_dict()
    modes = [g["mode"] for g in result["grasps"]]
    assert modes[0] == "semi-autonomous" and len(modes) >= 2
    assert set(modes[1:]) == {"autonomous"}
    assert [g["by"] for g in result["grasps"]][:2] == ["operator", "policy"]
    kinds = [e["kind"] for e in result["events"]]
    assert kinds.index("choose") < kinds.index("switch")
    switch = next(e for e in result["events"] if e["kind"] == "switch")
    assert switch["detail"] == "semi-autonomous -> autonomous"
    assert result["grasps"][0]["sim_time_s"] <= switch["t"] <= result["grasps"][1]["sim_time_s"]
    assert result["mode"] == "semi-autonomous"


def test_the_terminal_operator_runs_a_short_episode_through_a_pseudo_terminal(
    tmp_path: Path, bar: str
) -> None:
    """`affordgrasp run --mode semi-autonomous --operator terminal` in a pseudo-terminal: the
    look is shown as a table with a picture file, a mistyped command and an unknown id are
    answered with what was wrong, and a green id typed in clears the box."""
    pexpect = pytest.importorskip("pexpect")
    out = tmp_path / "result.json"
    args = ["-m", "affordgrasp.cli", "run", "--mode", "semi-autonomous", "--operator",
            "terminal", "--seed", "3", "--objects", bar, "--n-objects", "1",
            "--out", str(out)]  # fmt: skip
    child = pexpect.spawn(sys.executable, args, encoding="utf-8", timeout=180)
    try:
        child.expect(r"picture -> (\S+)")
        picture = Path(child.match.group(1))
        child.expect(r"\n> ")
        table = child.before
        green = re.findall(
            r"^\s*(\d+)\s+[-+]\d\.\d+\s+[-+]\d\.\d+\s+[-+]\d\.\d+\s+\S+cm\s+green", table, re.M
        )
        assert green, f"no green row in the table:\n{table}"
        child.sendline("hello")
        child.expect("not a command")
        child.expect(r"> ")
        child.sendline("99999")
        child.expect("refused: no affordance has id 99999")
        child.expect(r"> ")
        child.sendline(green[0])
        child.expect(r"execution: placed")
        child.expect(pexpect.EOF)
    finally:
        child.close()
    assert child.exitstatus == 0
    assert picture.is_file() and picture.stat().st_size > 1000
    doc = json.loads(out.read_text())
    assert doc["objects_cleared"] == 1 and doc["grasp_executions"] == 1
    assert doc["grasps"][0]["mode"] == "semi-autonomous" and doc["grasps"][0]["by"] == "operator"
    assert [e["kind"] for e in doc["events"]][:2] == ["refused", "choose"]


def test_the_robot_loop_needs_neither_the_simulated_cell_nor_the_referee() -> None:
    """Importing the loop loads no simulated cell, simulated robot, experiment or referee: a
    real robot's driver runs it against the ``Robot`` protocol alone."""
    import subprocess

    code = (
        "import sys, affordgrasp.loop; "
        "bad = sorted(m for m in sys.modules if m.startswith(('affordgrasp.sim.cell', "
        "'affordgrasp.sim.sim_robot', 'affordgrasp.experiments'))); print(bad)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]", out


def test_a_pull_offered_in_the_manual_mode_is_made_when_chosen_and_then_stale(
    one_bar: Cell1,
) -> None:
    """The bar laid 1 cm from the right wall: the manual mode's offer holds the pull the robot
    would make; choosing its id drags the bar away from the wall, and the same id is stale
    afterwards."""
    robot = one_bar.restore()
    cell = one_bar.cell
    box = cell.source_box
    wall_y = box.center[1] - box.size[1] / 2
    adr = int(cell._qpos_adr[0])  # test set-up: the bar put by hand next to the wall
    cell.data.qpos[adr : adr + 7] = [
        box.center[0],
        wall_y + 0.0325,
        box.floor_z + 0.025,
        1,
        0,
        0,
        0,
    ]
    mujoco.mj_forward(cell.model, cell.data)
    robot.wait(1.0)
    y0 = float(cell.object_states()[0].com[1])
    op = Scripted([], robot=robot)
    loop = _loop(one_bar, robot, op, "manual")
    offer = loop.look()
    assert len(offer.pulls) == 1, "a bar against a wall should get a pull"
    pull = offer.pulls[0]
    assert pull.id not in {a.id for a in offer.affordances}
    op.script = [Choose(pull.id)]
    action = loop.decide(offer)
    assert isinstance(action, PullAction)
    record = loop.act(action)
    assert isinstance(record, dict) and record["outcome"] == "pulled", record
    robot.wait(0.5)
    assert float(cell.object_states()[0].com[1]) - y0 > 0.01, "the bar should leave the wall"
    op.script = [Choose(pull.id), Stop()]
    assert isinstance(loop.decide(offer), Finish)
    assert f"affordance {pull.id} is stale" in next(
        e.detail for e in loop.events if e.kind == "refused"
    )


def test_the_scripted_expert_chooses_a_green_grasp_on_the_bar_lying_on_top(bar: str) -> None:
    """Two bars crossed, one lying on the other: the scripted semi-autonomous expert (no errors)
    chooses a green grasp on the upper bar, near its middle, though the lower bar has green
    grasps too."""
    specs = [load_object(bar).renamed(f"user{i}_bar") for i in range(2)]
    cell, _ = build_scene(specs, seed=np.random.default_rng(5), config=CellConfig(robot=True))
    box = cell.source_box
    x, y, floor = box.center[0], box.center[1], box.floor_z
    turned = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]  # 90° about the vertical
    for k, pose in enumerate(
        ([x, y, floor + 0.0235, 1, 0, 0, 0], [x, y, floor + 0.07, *turned])
    ):  # test set-up: the bars put by hand
        adr = int(cell._qpos_adr[k])
        cell.data.qpos[adr : adr + 7] = pose
    mujoco.mj_forward(cell.model, cell.data)
    robot = SimRobot(cell, camera_noise_seed=5)
    robot.wait(1.0)
    states = cell.object_states()
    upper = int(np.argmax([s.com[2] for s in states]))
    assert states[upper].com[2] - states[1 - upper].com[2] > 0.03, "one bar should lie on the other"
    boxes = {"source": cell.source_box, "target": cell.target_box}
    operator = ScriptedOperator(cell, seed=0, error_rate=0.0)
    loop = RobotLoop(robot, ArmKinematics(boxes), boxes, operator=operator, mode="semi-autonomous")
    offer = loop.look()
    green = _green(offer)
    below = [a for a in green if a.position[2] < states[upper].aabb_min[2]]
    assert below, "the lower bar should have green grasps too"
    decision = operator.decide(offer)
    assert isinstance(decision, Choose)
    chosen = offer.by_id(decision.id)
    assert chosen is not None and any(chosen is a for a in green)
    assert chosen.position[2] > states[upper].aabb_min[2], "a grasp on the upper bar"
    assert np.linalg.norm(chosen.position[:2] - states[upper].com[:2]) < 0.05


def test_the_scripted_manual_operator_draws_where_the_hand_has_room_from_the_walls(
    bar: str,
) -> None:
    """A bar lying straight out from the wall nearest the robot, one end 1.5 cm from it: the
    scripted manual operator (no pixel noise) draws its line over the bar's half away from
    that wall, not over its middle, and the grasp the line gives carries the bar's segment, so
    that the motion planner does not take the bar's own points for an obstacle."""
    spec = load_object(bar).renamed("user0_bar")
    cell, _ = build_scene([spec], seed=np.random.default_rng(3), config=CellConfig(robot=True))
    box = cell.source_box
    near_wall = box.center[0] - box.size[0] / 2
    middle = np.array([near_wall + 0.015 + 0.1, box.center[1] + 0.05, box.floor_z + 0.0235])
    adr = int(cell._qpos_adr[0])
    cell.data.qpos[adr : adr + 7] = [*middle, 1, 0, 0, 0]  # test set-up: the bar put by hand
    mujoco.mj_forward(cell.model, cell.data)
    robot = SimRobot(cell, camera_noise_seed=3)
    robot.wait(0.5)
    boxes = {"source": cell.source_box, "target": cell.target_box}
    operator = ScriptedOperator(cell, seed=0, pixel_noise=0.0)
    loop = RobotLoop(robot, ArmKinematics(boxes), boxes, operator=operator, mode="manual")
    offer = loop.look()
    action = loop.decide(offer)
    assert isinstance(action, GraspAction) and action.by == "line"
    grasp = action.affordance
    assert grasp.position[0] - middle[0] > 0.03, "over the half away from the near wall"
    assert abs(grasp.closing[1]) > 0.9, "closing across the bar"
    assert offer.segmentation is not None
    seg = offer.segmentation
    on_bar = np.linalg.norm(seg.cloud.points[:, :2] - middle[:2], axis=1) < 0.1
    bar_labels = set(np.unique(seg.labels[on_bar & (seg.labels >= 0)]).tolist())
    assert grasp.segment in bar_labels, "the grasp carries the bar's segment"
