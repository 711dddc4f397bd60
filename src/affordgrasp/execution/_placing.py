"""Where an arm can release an object over the target box: candidate TCP poses above it, the
reachable ones in order, and whether an arm can carry objects there at all (``can_place``, which
the feasibility labels ask before they take a grasp with that arm).
"""

from __future__ import annotations

import weakref
from collections.abc import Iterator, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.execution._kinematics import ArmKinematics
from affordgrasp.execution._variants import turn_about_z
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.robot import Arm

__all__ = [
    "R_TOP_DOWN",
    "SAFE_HEIGHT",
    "can_place",
    "find_place_poses",
    "place_candidates",
    "top_down_at",
    "top_down_rotations",
]

# Height above a box's rim at which the hand moves freely (ExecutorConfig.safe_height), m.
SAFE_HEIGHT = 0.06


R_TOP_DOWN = np.diag([1.0, -1.0, -1.0])


def _yaw_of(R_robot_tcp: NDArray[np.float64]) -> float:
    """Heading of the TCP's closing (x) axis in the horizontal plane, rad (0 for a top-down
    TCP whose x is along the robot's x)."""
    x = R_robot_tcp[:, 0]
    if np.hypot(x[0], x[1]) < 1e-6:  # closing vertical: take the palm's width axis instead
        y = R_robot_tcp[:, 1]
        return float(np.arctan2(y[1], y[0]) - np.pi / 2)
    return float(np.arctan2(x[1], x[0]))


def place_candidates(
    target_box: BoxSpec,
    R_robot_tcp: NDArray[np.float64],
    *,
    heights: Sequence[float] = (0.08, 0.05, 0.12),
    hang: float = 0.0,
) -> list[SE3]:
    """TCP poses above ``target_box``'s centre to release an object from, in order of
    preference: for each height over the rim, the held orientation itself, then top-down
    orientations on a fixed 30° grid of headings, nearest the held heading first.

    An object reaching ``hang`` m below the hand is released high enough to end 3 cm above
    the box's floor at worst: heights are raised to ``hang`` less the box's depth plus 3 cm.
    """
    low = hang - target_box.size[2] + 0.03
    heights = list(dict.fromkeys(max(h, low) for h in heights))
    top_down = top_down_rotations(R_robot_tcp)
    out = []
    for dz in heights:
        p = np.array([target_box.center[0], target_box.center[1], target_box.top_z + dz])
        out.append(SE3.from_rotation_and_translation(R_robot_tcp, p))
        out.extend(
            SE3.from_rotation_and_translation(R, p)
            for R in top_down
            if not np.allclose(R, R_robot_tcp, atol=1e-9)  # held top-down: already first
        )
    return out


def top_down_rotations(R_robot_tcp: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """Top-down TCP orientations on a fixed 30° grid of headings, nearest the heading of
    ``R_robot_tcp`` first."""
    yaw_now = _yaw_of(R_robot_tcp)
    grid = np.deg2rad(np.arange(0.0, 360.0, 30.0))
    order = np.argsort(np.abs((grid - yaw_now + np.pi) % (2 * np.pi) - np.pi))
    return [top_down_at(float(a)) for a in grid[order]]


def top_down_at(heading: float) -> NDArray[np.float64]:
    """The top-down TCP orientation (approach along the robot's -z) whose closing (x) axis
    has ``heading``, rad."""
    return turn_about_z(np.rad2deg(heading)) @ R_TOP_DOWN


def find_place_poses(
    kinematics: ArmKinematics,
    arm: Arm,
    target_box: BoxSpec,
    *,
    R_robot_tcp: NDArray[np.float64],
    q_seed: ArrayLike,
    q_other: ArrayLike | None = None,
    hang: float = 0.0,
) -> Iterator[tuple[SE3, NDArray[np.float64]]]:
    """Every reachable, collision-free release pose of :func:`place_candidates`, in its
    order, with its joint positions (solved lazily: the first costs no more than one)."""
    for T in place_candidates(target_box, R_robot_tcp, hang=hang):
        if kinematics.hand_collisions(arm, T):
            continue
        ik = kinematics.solve_ik(arm, T, q_seed=q_seed, avoid_collisions=True, q_other=q_other)
        if ik.success and not ik.contacts:
            yield T, ik.q


def can_place(
    kinematics: ArmKinematics,
    arm: Arm,
    target_box: BoxSpec,
    *,
    q_current: ArrayLike,
    q_other: ArrayLike | None = None,
) -> str | None:
    """Why ``arm`` cannot carry objects into ``target_box``, or None when it can: it needs a
    release pose above the box and a collision-free joint path to it from a top-down pose
    above every other known box (where it lifts objects).

    The answer depends on the known boxes and the other arm, not on where ``arm`` is now
    (``q_current`` only seeds the IK): it is kept per self-model, target box and other arm's
    joints (to 1 mrad), and the first answer serves every later look."""
    other = None if q_other is None else np.asarray(q_other, dtype=np.float64)
    key = (arm, target_box, None if other is None else tuple(np.round(other, 3).tolist()))
    known = _PLACEABLE.setdefault(kinematics, {})
    if key not in known:
        known[key] = _placing_verdict(kinematics, arm, target_box, q_current, q_other)
    return known[key]


# Per self-model, the answers of ``can_place``; a self-model's boxes never change.
_PLACEABLE: weakref.WeakKeyDictionary[ArmKinematics, dict[object, str | None]] = (
    weakref.WeakKeyDictionary()
)


def _placing_verdict(
    kinematics: ArmKinematics,
    arm: Arm,
    target_box: BoxSpec,
    q_seed: ArrayLike,
    q_other: ArrayLike | None,
) -> str | None:
    """``can_place``'s answer, planned afresh from ``q_seed``."""
    found = next(
        find_place_poses(
            kinematics, arm, target_box, R_robot_tcp=R_TOP_DOWN, q_seed=q_seed, q_other=q_other
        ),
        None,
    )
    if found is None:
        return f"the {arm} arm cannot reach a release pose above the target box"
    _, q_place = found
    for name, box in kinematics.boxes.items():
        if box == target_box:
            continue
        above = np.array([box.center[0], box.center[1], box.top_z + SAFE_HEIGHT + 0.1])
        ik = kinematics.solve_ik(
            arm,
            SE3.from_rotation_and_translation(R_TOP_DOWN, above),
            q_seed=q_place,
            symmetric=True,
            avoid_collisions=True,
            q_other=q_other,
        )
        if not ik.success or ik.contacts:
            return f"the {arm} arm cannot reach above the {name}"
        if kinematics.plan_joint_path(arm, ik.q, q_place, q_other=q_other) is None:
            return f"the {arm} arm finds no collision-free way from the {name} to the target box"
    return None
