"""Planning a pull (beyond the paper): which arm presses its open hand on an object lying
against a wall and drags it away, planned like a grasp's approach (``plan_grasp``) from above.

The palm lies flat and may take any heading. The fingertips point at the wall, the hand turned
about the palm's width axis so that the wrist rises steeply behind them (``FINGERTIP_TILTS_DEG``)
and stays out over the box; the TCP is placed so that the lowest point of the four fingers
meets the contact.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.affordances import PullAffordance
from affordgrasp.execution._feasibility import (
    GraspPlan,
    plan_grasp,
    straight_up,
    sweep_top,
)
from affordgrasp.execution._kinematics import ArmKinematics
from affordgrasp.execution._placing import top_down_at
from affordgrasp.execution._variants import turn_about_y
from affordgrasp.geometry import SE3
from affordgrasp.robot import Arm

__all__ = ["FINGERTIP_TILTS_DEG", "PULL_HEADINGS_DEG", "PullPlan", "fingertip_offset", "plan_pull"]


@dataclass(frozen=True)
class PullPlan:
    """How one arm takes a pull: the palm comes down on the object like a grasp's approach
    (``press``, whose grasp pose is the palm's centre at the contact), then drags.

    Attributes:
        press: Pre-pose and contact, as for a grasp (the hand stays open).
        T_robot_tcp_end: TCP at the end of the drag.
        q_end: (8,) joint positions there, rad.
    """

    press: GraspPlan
    T_robot_tcp_end: SE3
    q_end: NDArray[np.float64]

    @property
    def arm(self) -> Arm:
        return self.press.arm


# Headings tried for the palm on a pull, degrees: the hand lies flat, so any heading presses.
PULL_HEADINGS_DEG: tuple[float, ...] = tuple(float(a) for a in range(0, 360, 30))

# Turns about the TCP's y axis (the palm's width) of a fingertip pull, in the order tried,
# degrees: negative raises the wrist and lowers the fingertips, as the grasps' tilts do.
FINGERTIP_TILTS_DEG: tuple[float, ...] = (-45.0, -60.0, -30.0)

# The four fingers' distal links: what a fingertip pull presses with.
_FINGERTIPS = ("index_distal", "middle_distal", "ring_distal", "pinky_distal")


def fingertip_offset(
    kinematics: ArmKinematics, arm: Arm, R_robot_tcp: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(3,) from the TCP to the middle of the fingers' lowest points, robot frame, m, for the
    open hand of ``arm`` turned ``R_robot_tcp``: where a fingertip pull meets the object."""
    lowest = []
    for g in kinematics.rigid_hand_geoms(arm):
        if g.shape != "capsule" or not g.name.endswith(_FINGERTIPS):
            continue
        R = R_robot_tcp @ g.T_tcp_geom.rotation()
        centre = R_robot_tcp @ g.T_tcp_geom.translation
        radius, half_length = g.size[0], g.size[1]
        ends = centre + np.outer((-half_length, half_length), R[:, 2])
        end = ends[int(np.argmin(ends[:, 2]))]
        lowest.append(end - np.array([0.0, 0.0, radius]))
    if not lowest:
        raise ValueError(f"the {arm} hand has no finger links named {_FINGERTIPS}")
    return np.mean(lowest, axis=0)


def plan_pull(
    kinematics: ArmKinematics,
    pull: PullAffordance,
    arm: Arm,
    *,
    q_current: ArrayLike,
    q_other: ArrayLike | None = None,
    prepose_offset: float = 0.12,
    palm_depth: float = 0.03,
    fingertip_depth: float = 0.015,
    headings_deg: Sequence[float] = PULL_HEADINGS_DEG,
    fingertip_tilts_deg: Sequence[float] = FINGERTIP_TILTS_DEG,
) -> PullPlan | None:
    """The first hand pose at which ``arm`` can press on ``pull.contact`` with ``pull.tool``
    (pre-pose, contact, the hand's way down clear of the boxes), drag all the way without
    the hand or the arm touching a box or the robot, and from there rise straight out of the
    box; None when none works. The palm tries
    ``headings_deg``; the fingertips point at the wall and try ``fingertip_tilts_deg``.

    Args:
        kinematics: The robot's self-model with the known boxes.
        pull: Where to press and which way to drag.
        arm: "right" or "left".
        q_current: (8,) current joint positions of ``arm``, rad.
        q_other: (8,) joint positions of the other arm (default home).
        prepose_offset: Height of the pre-pose above the contact, m.
        palm_depth: How far the TCP lies below the palm's face, m: the TCP's target sits this
            far under the contact so the guarded approach meets the top first.
        fingertip_depth: The same for the fingertips: their target lies this far under the
            contact, m.
        headings_deg: Headings of the palm's closing axis to try, degrees.
        fingertip_tilts_deg: Turns of the fingertip pull's hand about the palm's width axis.
    """
    q_cur = np.asarray(q_current, dtype=np.float64)
    for T in _press_poses(
        kinematics, pull, arm, palm_depth, fingertip_depth, headings_deg, fingertip_tilts_deg
    ):
        p = T.translation
        press = plan_grasp(
            kinematics,
            T,
            arm,
            q_current=q_cur,
            q_other=q_other,
            prepose_offset=prepose_offset,
            tilts_deg=(0.0,),
            flips=False,
            lift_height=0.0,
            level=False,
            yaws_deg=(),  # the pull's own headings turn it
            room=0.0,  # a press next to a wall is meant to be there
        )
        if not press.feasible:
            continue
        T_end = SE3.from_rotation_and_translation(
            press.T_robot_tcp_grasp.rotation(), p + pull.distance * pull.direction
        )
        steps = np.linspace(0.0, 1.0, max(2, int(np.ceil(pull.distance / 0.02)) + 1))[1:]
        if any(
            kinematics.hand_collisions(
                arm,
                SE3.from_rotation_and_translation(
                    T_end.rotation(), p + s * pull.distance * pull.direction
                ),
            )
            for s in steps
        ):
            continue
        ik = kinematics.solve_ik(
            arm, T_end, q_seed=press.q_grasp, avoid_collisions=True, q_other=q_other
        )
        if not ik.success or ik.contacts:
            continue
        # The hand leaves the way it goes everywhere in the box: straight up, here from
        # where the drag ends, past the other arm.
        why, _ = straight_up(
            kinematics, arm, T_end, ik.q, sweep_top(kinematics, T_end), q_other=q_other, along=True
        )
        if why is None:
            return PullPlan(press, T_end, ik.q)
    return None


def _press_poses(
    kinematics: ArmKinematics,
    pull: PullAffordance,
    arm: Arm,
    palm_depth: float,
    fingertip_depth: float,
    headings_deg: Sequence[float],
    fingertip_tilts_deg: Sequence[float],
) -> list[SE3]:
    """The TCP poses a pull may press from, in the order tried."""
    if pull.tool == "palm":
        p = pull.contact - np.array([0.0, 0.0, palm_depth])
        return [
            SE3.from_rotation_and_translation(top_down_at(np.deg2rad(h)), p) for h in headings_deg
        ]
    # The fingers (the TCP's x) point at the wall: against the drag.
    heading = float(np.arctan2(-pull.direction[1], -pull.direction[0]))
    out = []
    for tilt in fingertip_tilts_deg:
        R = top_down_at(heading) @ turn_about_y(float(tilt))
        p = (
            pull.contact
            - fingertip_offset(kinematics, arm, R)
            - np.array([0.0, 0.0, fingertip_depth])
        )
        out.append(SE3.from_rotation_and_translation(R, p))
    return out
