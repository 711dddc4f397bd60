"""Executing a pull: the DRAG phase, after the palm met the object (``GraspExecutor.pull``).

``plan_pull`` (feasibility) decides where the open palm presses and how far it drags; here the
TCP goes on down to load the contact, until the wrist force has grown by ``press_force`` from
the touch or at most ``press_depth`` (the servos' stiffness turns the commanded depth into the
normal force that drags by friction), waits for the press force to settle, and drags along the
plan at ``drag_speed``, keeping the commanded height. Pressing harder does not drag better: the
object's friction on the floor grows with the press as the hand's on the object does, and past
about a hundred newtons the arm stalls on it. The drag stops early, not as a failure, when the
wrist force changes by more than ``drag_force`` from the loaded press: the object met a wall or
another object.
"""

from __future__ import annotations

import numpy as np

from affordgrasp.execution._motion import MotionPlanner
from affordgrasp.execution._pull_plan import PullPlan
from affordgrasp.execution._run import Run
from affordgrasp.geometry import SE3


def press_and_drag(run: Run, motion: MotionPlanner, plan: PullPlan) -> None:
    """Press the palm (or the fingertips), which touch the object, further down until the
    press is firm (``press_force``, at most ``press_depth``) and drag it by the plan's shift
    (``T_robot_tcp_end`` less the press pose), on ``run``'s arm."""
    c = run.config
    q = run.q()
    T_now = run.kinematics.fk(run.arm, q)
    T_deepest = SE3.from_rotation_and_translation(
        T_now.rotation(), T_now.translation - np.array([0.0, 0.0, c.press_depth])
    )
    press = motion.cartesian(T_now, T_deepest, q, run.state(), v_max=c.approach_speed, what="press")
    f_touch = run.mean_force(q)

    def firm() -> bool:
        return float(np.linalg.norm(run.force() - f_touch)) > c.press_force

    run.follow(press, guard=firm, settle=False)
    q_press = run.q_commanded  # where the press stopped: the targets last sent
    assert q_press is not None  # mean_force(q) sent targets
    run.hold(0.1, q_press)  # let the press force settle: the drag's reference
    # The drag keeps the commanded press height (the measured TCP stays higher, held up by the
    # object: that difference is what presses).
    T_press = run.kinematics.fk(run.arm, q_press)
    shift = plan.T_robot_tcp_end.translation - plan.press.T_robot_tcp_grasp.translation
    T_end = SE3.from_rotation_and_translation(T_press.rotation(), T_press.translation + shift)
    f0 = run.mean_force(q_press)

    def guard() -> bool:
        df = float(np.linalg.norm(run.force() - f0))
        if df > c.drag_force:
            run.event("contact", f"the drag stopped: wrist force changed by {df:.1f} N")
            return True
        return False

    drag = motion.cartesian(T_press, T_end, q_press, run.state(), v_max=c.drag_speed, what="drag")
    run.follow(drag, guard=guard)
