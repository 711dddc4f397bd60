"""SimRobot: the simulated ARMAR-6 behind the Robot protocol, on real MuJoCo physics."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("armar")

from affordgrasp.errors import InputError
from affordgrasp.execution import ArmKinematics
from affordgrasp.geometry import SE3
from affordgrasp.robot import BODY_JOINTS, CameraFrame, Robot, urdf_arm_joints
from affordgrasp.sim import robot as armar
from affordgrasp.sim.cell import ROBOT_PREFIX, Cell, CellConfig
from affordgrasp.sim.sim_robot import SimRobot

pytestmark = pytest.mark.sim

G = 9.81


@pytest.fixture(scope="module")
def cell() -> Cell:
    return Cell([], config=CellConfig(robot=True))


@pytest.fixture()
def robot(cell: Cell) -> SimRobot:
    """The robot in its home pose at rest, hands open (each test starts from there)."""
    cell.data.time = 0.0
    armar.set_home(cell.model, cell.data, layout=armar.ArmarLayout(prefix=ROBOT_PREFIX))
    return SimRobot(cell)


def test_sim_robot_is_a_robot_and_needs_the_robot_in_the_cell(robot: SimRobot) -> None:
    """SimRobot satisfies the Robot protocol; a cell without the robot is refused."""
    assert isinstance(robot, Robot)
    assert robot.arms == ("right", "left")
    with pytest.raises(InputError, match="robot=True"):
        SimRobot(Cell([]))
    with pytest.raises(InputError, match="multiple"):
        SimRobot(robot.cell, control_dt=0.003)


def test_joint_positions_are_the_body_joints_encoders_by_their_urdf_names(
    robot: SimRobot,
) -> None:
    """joint_positions gives the torso, the head and both arms by the URDF's joint names: each
    arm's as arm_joint_positions reads them once the encoders are sampled, the torso and head
    as the simulator's joints; the platform's view of the robot passes them through."""
    from affordgrasp.execution._stance import BaseFrameRobot

    for arm in robot.arms:
        robot.set_arm_targets(arm, robot.arm_joint_positions(arm) + 0.1)
    robot.wait(1.0)
    q = robot.joint_positions()
    assert list(q) == list(BODY_JOINTS)
    for arm in robot.arms:
        np.testing.assert_allclose(
            [q[j] for j in urdf_arm_joints(arm)], robot.arm_joint_positions(arm), atol=1e-3
        )
    d, m = robot.data, robot.model
    for ours, urdf in (("torso", "torso_joint"), ("head_pan", "head_pan_joint")):
        assert q[urdf] == pytest.approx(d.qpos[m.joint(ROBOT_PREFIX + ours).qposadr[0]], abs=1e-4)
    at = BaseFrameRobot(robot, SE3.identity())
    assert isinstance(at, Robot) and at.joint_positions() == q


def test_wait_advances_whole_ticks_and_runs_tick_callbacks(robot: SimRobot) -> None:
    """wait(0.05) is 5 ticks of 10 ms; each runs the callbacks; a removed callback stops."""
    ticks: list[float] = []
    remove = robot.add_tick_callback(lambda r: ticks.append(r.time()))
    t0 = robot.time()
    robot.wait(0.05)
    assert robot.time() == pytest.approx(t0 + 0.05, abs=1e-9)
    np.testing.assert_allclose(np.diff([t0, *ticks]), 0.01, atol=1e-9)
    remove()
    robot.wait(0.02)
    assert len(ticks) == 5


def test_arm_tracks_joint_targets_and_tcp_pose_is_fk_of_the_measured_joints(
    robot: SimRobot,
) -> None:
    """Targets 0.2 rad away are reached within 0.01 rad; tcp_pose equals the self-model's FK
    of the measured joints within 1 mm and 0.1°."""
    kin = ArmKinematics()
    for arm in robot.arms:
        target = robot.arm_joint_positions(arm) + np.array(
            [0.2, -0.2, 0.2, 0.2, -0.2, 0.2, 0.2, -0.2]
        )
        robot.set_arm_targets(arm, target)
    robot.wait(1.5)
    for arm in robot.arms:
        q = robot.arm_joint_positions(arm)
        assert np.max(np.abs(q - robot.arm_joint_targets(arm))) < 0.01
        T_sim, T_model = robot.tcp_pose(arm), kin.fk(arm, q)
        assert np.linalg.norm(T_sim.translation - T_model.translation) < 1e-3
        cos = (np.trace(T_sim.rotation().T @ T_model.rotation()) - 1) / 2
        assert np.rad2deg(np.arccos(min(1.0, cos))) < 0.1
    with pytest.raises(InputError, match="8 finite"):
        robot.set_arm_targets("right", np.zeros(7))


def test_wrist_wrench_reads_the_hand_weight_upwards_in_the_robot_frame(robot: SimRobot) -> None:
    """At rest the F/T force is the hand's weight pointing up (robot frame), within 10 %."""
    robot.wait(0.3)
    model = robot.model
    for arm in robot.arms:
        mass = model.body_subtreemass[model.body(robot.layout.hand_body(arm)).id]
        wrench = robot.wrist_wrench(arm)
        assert wrench.shape == (6,)
        assert wrench[2] == pytest.approx(mass * G, rel=0.1)
        assert np.linalg.norm(wrench[:2]) < 0.1 * mass * G


def test_hand_closes_on_air_to_empty_and_opens_again(robot: SimRobot) -> None:
    """Commanded closed on nothing the closure reaches the empty threshold; open returns to 0."""
    robot.set_hand("right", 1.0)
    robot.wait(0.8)
    assert robot.hand_closure("right") >= 0.97
    assert robot.hand_closure("left") < 0.05
    robot.set_hand("right", 0.0)
    robot.wait(0.8)
    assert robot.hand_closure("right") < 0.05


def test_capture_gives_a_camera_frame_cloud_that_sees_the_source_box(robot: SimRobot) -> None:
    """A frame holds camera-frame points whose robot-frame image covers the source box floor."""
    frame = robot.capture()
    assert isinstance(frame, CameraFrame)
    assert frame.cloud_camera.frame == "camera" and len(frame.cloud_camera) > 10000
    assert frame.stamp == pytest.approx(robot.time())
    assert frame.rgb is not None and frame.rgb.size == (640, 480)
    points = frame.T_robot_camera.apply(frame.cloud_camera.points)
    box = robot.cell.source_box
    over_floor = box.wall_distance(points) > 0.01
    floor = over_floor & (np.abs(points[:, 2] - box.floor_z) < 0.01)
    assert floor.sum() > 5000, "the head camera should see the empty box's floor"


def test_a_robot_without_colour_sees_the_same_points_with_no_image(cell: Cell) -> None:
    """``colour=False``: a frame carries no colour image and no point colours, and the same
    points, with the same camera noise, as a robot that draws colour."""
    frames = []
    for colour in (True, False):
        armar.set_home(cell.model, cell.data, layout=armar.ArmarLayout(prefix=ROBOT_PREFIX))
        frames.append(SimRobot(cell, camera_noise_seed=3, colour=colour).capture())
    with_colour, without = frames
    assert with_colour.rgb is not None and with_colour.cloud_camera.colors is not None
    assert without.rgb is None and without.cloud_camera.colors is None
    np.testing.assert_array_equal(without.cloud_camera.points, with_colour.cloud_camera.points)


def test_a_paced_robot_moves_at_the_wall_clocks_pace_and_never_rushes_after_a_hold(
    robot: SimRobot,
) -> None:
    """With a ``Pacer`` the simulated time keeps to ``speed`` times the wall clock's; held
    for a while (an operator deciding), it goes on at that pace instead of catching up."""
    from affordgrasp.sim.pace import Pacer

    remove = robot.add_tick_callback(Pacer(1.0))
    try:
        t0 = time.monotonic()
        robot.wait(0.5)
        assert time.monotonic() - t0 >= 0.45
        time.sleep(0.6)  # held: nothing steps
        t0 = time.monotonic()
        robot.wait(0.3)
        assert time.monotonic() - t0 >= 0.25, "it rushed to catch up the hold"
    finally:
        remove()
    fast = robot.add_tick_callback(Pacer(5.0))
    try:
        t0 = time.monotonic()
        robot.wait(1.0)
        assert 0.17 <= time.monotonic() - t0 < 0.6
    finally:
        fast()
    with pytest.raises(InputError, match="speed"):
        Pacer(0.0)
