"""Stances: a grasp the start stance cannot take is labelled and reached from another one."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from affordgrasp.affordances import GraspAffordance, grasp_frame  # noqa: E402
from affordgrasp.execution import ArmKinematics, GraspExecutor, Phase, label_affordances  # noqa: E402
from affordgrasp.execution._stance import (  # noqa: E402
    CLEAR_OF_TABLE_X,
    DEFAULT_STANCES,
    BaseFrameRobot,
    Stance,
    StanceModels,
    boxes_seen_from,
    route,
)
from affordgrasp.geometry import SE3, BoxSpec, quaternion_from_matrix  # noqa: E402
from affordgrasp.loop._loop import grasp_from_another_stance  # noqa: E402
from affordgrasp.robot import drive_to  # noqa: E402
from affordgrasp.sim.cell import Cell, CellConfig  # noqa: E402
from affordgrasp.sim.objects import ObjectSpec, Part, body_name  # noqa: E402
from affordgrasp.sim.sim_robot import SimRobot  # noqa: E402

pytestmark = pytest.mark.sim
RADIUS = 0.03


def test_boxes_seen_from_a_stance_are_the_same_boxes_in_its_frame() -> None:
    """A box's corners mapped into the platform's frame are the moved box's corners."""
    box = BoxSpec(center=(0.66, 0.0, 0.91), size=(0.56, 0.76, 0.22), yaw=0.1)
    stance = Stance(-0.25, 0.2, 0.3)
    moved = boxes_seen_from({"b": box}, stance.T_odom_base())["b"]
    corner_box = np.array([0.28, 0.38, 0.11])
    in_odom = np.asarray(box.center) + box.R_robot_box() @ corner_box
    in_base = stance.T_odom_base().inverse().apply(in_odom)
    assert np.allclose(in_base, np.asarray(moved.center) + moved.R_robot_box() @ corner_box)


def test_routes_go_back_before_they_go_sideways() -> None:
    home, left = Stance(0.0, 0.0), Stance(-0.25, 0.2)
    assert route(home, Stance(-0.1, 0.0)) == [Stance(-0.1, 0.0)]
    assert route(home, left) == [Stance(CLEAR_OF_TABLE_X, 0.0), left]
    assert route(left, home) == [Stance(CLEAR_OF_TABLE_X, 0.2), Stance(CLEAR_OF_TABLE_X, 0.0), home]


def _pipe() -> ObjectSpec:
    """A 16 cm PVC rod along its z axis."""
    q = (1.0, 0.0, 0.0, 0.0)
    return ObjectSpec(
        name="pipe", kind="probe", parts=(Part("cylinder", (RADIUS, 0.08, 0.0), (0, 0, 0), q),),
        mass=0.3, friction=0.8, color=(0.8, 0.5, 0.2, 1.0), source="probe", material="pvc",
    )  # fmt: skip


def test_a_grasp_unreachable_from_the_start_stance_is_reached_from_another() -> None:
    """A pipe lying across the box with its end against the left wall, grasped 4 cm from that
    wall closing along it: no arm takes it from the start stance, one does from a stance back
    and to the right; the platform drives there by its route, the hand arrives over the grasp,
    and the platform drives back to the start."""
    cell = Cell([_pipe()], config=CellConfig(robot=True, mobile_base=True))
    cell.drop_objects(np.random.default_rng(0))
    m, d, box = cell.model, cell.data, cell.source_box
    body = m.body(body_name(cell.objects[0])).id
    qadr = m.jnt_qposadr[m.body_jntadr[body]]
    left_y = box.center[1] + box.size[1] / 2
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # the pipe's axis along y
    d.qpos[qadr : qadr + 3] = [0.74, left_y - 0.09, box.floor_z + RADIUS + 0.002]
    d.qpos[qadr + 3 : qadr + 7] = quaternion_from_matrix(R)  # test set-up, as a person would
    mujoco.mj_forward(m, d)
    assert cell.settle(max_time=1.0).settled
    robot = SimRobot(cell, camera_noise_seed=1)
    boxes = {"source": cell.source_box, "target": cell.target_box}
    kin = ArmKinematics(boxes)
    top = float(cell.object_states()[0].aabb_max[2])
    T = grasp_frame(np.array([0.74, left_y - 0.04, top - 0.01]), np.array([0, 0, -1.0]),
                    np.array([1.0, 0.0, 0.0]))  # fmt: skip
    grasp = GraspAffordance(T, width=2 * RADIUS + 0.01)
    q_now = {arm: robot.arm_joint_positions(arm) for arm in robot.arms}
    (home,) = label_affordances([grasp], kin, q_current=q_now, target_box=cell.target_box)
    assert home.labels is not None and not home.labels.feasible

    executor = GraspExecutor(robot, kin)
    g = grasp_from_another_stance(
        [grasp], DEFAULT_STANCES, StanceModels(boxes, kin), robot, executor, boxes,
        None, True,
    )  # fmt: skip
    assert g is not None and g.stance != Stance(0.0, 0.0)
    assert g.in_base.labels is not None and g.in_base.labels.arm is not None
    arm = g.in_base.labels.arm
    for w in route(Stance(0.0, 0.0), g.stance):
        assert drive_to(robot, w.x, w.y, w.yaw)
    T_odom_base = robot.base_pose()
    assert np.allclose(T_odom_base.translation[:2], [g.stance.x, g.stance.y], atol=0.005)
    at = BaseFrameRobot(robot, T_odom_base)
    tcp_at_close: list[SE3] = []

    def on_phase(phase: Phase) -> None:
        if phase == Phase.CLOSE:
            tcp_at_close.append(robot.tcp_pose(arm))

    target = boxes_seen_from({"t": cell.target_box}, T_odom_base)["t"]
    GraspExecutor(at, g.kinematics).execute(g.in_base, arm, target_box=target, on_phase=on_phase)
    (tcp,) = tcp_at_close
    assert np.linalg.norm(tcp.translation[:2] - grasp.position[:2]) < 0.01  # odometry frame
    for w in route(g.stance, Stance(0.0, 0.0)):
        assert drive_to(robot, w.x, w.y, w.yaw)
    assert np.linalg.norm(robot.base_pose().translation) < 0.005
