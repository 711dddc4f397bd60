"""The ways a hand may take one grasp: the variants of its TCP pose that the labels try.

Closing has no sign, so the grasp turned 180° about its approach axis is the same grasp (a
flip). A power grasp wraps around the palm's width axis (the TCP's y), so small turns about it
keep the grasp (tilts). When no tilt fits, the hand is rolled about its closing axis, thumb side
down (rolls), and then turned about the robot's vertical (yaws). Each variant is tried by
``plan_grasp`` in the order ``hand_variants`` gives.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances import ExtractorConfig
from affordgrasp.execution._kinematics import R_FLIP_Z, ArmKinematics
from affordgrasp.geometry import SE3
from affordgrasp.robot import Arm

# Turns about the TCP's y axis tried in this order, degrees. -15° first: a hand turned so, its
# fingertips and thumb tip meet low, and low objects are held where the hand as extracted (0°)
# pushes them away; negative turns also lift ARMAR-6's forearm off the box floor. The floating
# hand's trials and the campaigns behind the order are in docs/results.md.
DEFAULT_TILTS_DEG: tuple[float, ...] = (-15.0, 0.0, -30.0, 15.0, 30.0)

# Rolls about the TCP's x axis (the closing direction) tried, degrees, after every tilt of the
# unrolled hand has failed, each at the first tilt: the palm leans, its thumb side down, so the
# wrist rises away from a wall the hand closes along. A positive roll lowers the thumb on
# either hand (``thumb_down_roll``); the other sense, thumb side up, holds little
# (docs/results.md).
DEFAULT_ROLLS_DEG: tuple[float, ...] = (45.0, 50.0, 40.0)

# Turns about the robot's vertical through the grasp centre tried, degrees, after every tilt
# and roll has failed, each at the first tilt: the closing direction then crosses the object
# at that angle, and the forearm, which lies along it, points away from the wall it met. The
# closing fingers turn the object square to them. The floating hand holds pipes, a canal, a
# bracket and a thick plate as often at 30° and 40° as square. In episodes grasps turned 30°
# held about as often as square ones and turned 40° less often, but without the 40° turns
# more objects were left (docs/results.md). A turn is tried only while the object's width
# along the turned closing direction fits the open hand (``MAX_OPENING``).
DEFAULT_YAWS_DEG: tuple[float, ...] = (30.0, -30.0, 40.0, -40.0)

# The widest the hand opens, m, and what an affordance's width adds to the object's extent.
MAX_OPENING = ExtractorConfig().max_opening
WIDTH_CLEARANCE = ExtractorConfig().clearance


@dataclass(frozen=True)
class HandVariant:
    """One way to take a grasp: the TCP pose and how it was turned from the affordance's."""

    T_robot_tcp: SE3
    flipped: bool
    tilt_deg: float
    roll_deg: float = 0.0
    yaw_deg: float = 0.0


def turn_about_y(deg: float) -> NDArray[np.float64]:
    """Rotation by ``deg`` degrees about y: post-multiplied, a turn about the TCP's y (the
    palm's width axis)."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def level_tilt_deg(R_robot_tcp: NDArray[np.float64]) -> float | None:
    """How far the TCP is turned about its y axis from level, degrees: the angle of its
    closing axis (x) below the horizontal, in the sense of ``grasp_variants``' tilts (a
    top-down TCP tilted by ``t`` has ``t``). None when the y axis is too steep for it to mean
    anything (more than 60° from horizontal)."""
    x_z, z_z = float(R_robot_tcp[2, 0]), float(R_robot_tcp[2, 2])
    if np.hypot(x_z, z_z) < 0.5:
        return None
    return float(np.degrees(np.arctan2(x_z, -z_z)))


def turn_about_z(deg: float) -> NDArray[np.float64]:
    """Rotation by ``deg`` degrees about z: pre-multiplied, a turn about the robot's vertical."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_fits(width: float | None, yaw_deg: float) -> bool:
    """A grasp ``width`` m wide (the object's extent plus ``WIDTH_CLEARANCE``) still fits the
    open hand with its closing direction turned ``yaw_deg`` about the vertical: the extent
    across grows as 1 / cos. True for an unknown width."""
    if width is None:
        return True
    c = WIDTH_CLEARANCE
    across = max(0.0, width - c) / np.cos(np.deg2rad(yaw_deg)) + c
    return bool(across <= MAX_OPENING)


def turn_about_x(deg: float) -> NDArray[np.float64]:
    """Rotation by ``deg`` degrees about x: post-multiplied, a roll about the TCP's x (the
    closing direction)."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def thumb_down_roll(kinematics: ArmKinematics, arm: Arm, roll_deg: float) -> float:
    """The turn about the TCP's x axis, degrees, that lowers ``arm``'s thumb side by
    ``roll_deg``: the thumb sits on one side of the palm's width axis (y), mirrored on the
    left hand, so the same lean has opposite signs on the two hands."""
    thumb = [g for g in kinematics.rigid_hand_geoms(arm) if "thumb" in g.name]
    y = float(np.mean([g.T_tcp_geom.translation[1] for g in thumb])) if thumb else 0.0
    # A point at (y, z) of the TCP frame turned by a about x goes to z' = y sin a + z cos a:
    # lowering it (z, the approach, points down) takes a with the sign of y.
    return float(roll_deg) if y >= 0 else -float(roll_deg)


def grasp_variants(
    T_robot_grasp: SE3, tilts_deg: Sequence[float] = DEFAULT_TILTS_DEG, *, level: bool = False
) -> list[tuple[SE3, bool, float]]:
    """(TCP pose, flipped, tilt in degrees) ways to take a grasp, in order of preference.

    With ``level``, each tilt is measured from level (the robot's horizontal) instead of from
    the affordance's own pose: the affordance is first turned about its y axis until its
    closing axis is horizontal. For a grasp low over a floor what the fingers meet depends on
    how the hand stands to the floor, not to the object's seen normals (which lean the
    extracted approach by up to ``ExtractorConfig.max_tilt_deg``)."""
    R = T_robot_grasp.rotation()
    p = T_robot_grasp.translation
    out = []
    for tilt in tilts_deg:
        for flipped in (False, True):
            R_f = R @ (R_FLIP_Z if flipped else np.eye(3))
            turn = float(tilt)
            own = level_tilt_deg(R_f) if level else None
            if own is not None:
                turn = float(tilt) - own
            R_tcp = R_f @ turn_about_y(turn)
            out.append((SE3.from_rotation_and_translation(R_tcp, p), flipped, float(tilt)))
    return out


# Grasps whose centre is lower than this above a known box's floor take their tilts from level
# (``grasp_variants(level=True)``), m: so low, what the fingers meet depends on how the hand
# stands to the floor, while higher up grasps held about equally at every tilt
# (docs/results.md).
LEVEL_BELOW = 0.03


def low_over_floor(kinematics: ArmKinematics, p: NDArray[np.float64]) -> bool:
    """The point ``p`` (3,) lies over a known box's floor, less than ``LEVEL_BELOW`` above it."""
    box = kinematics.box_under(p)
    return box is not None and bool(p[2] - box.floor_z < LEVEL_BELOW)


def hand_variants(
    kinematics: ArmKinematics,
    arm: Arm,
    T_robot_grasp: SE3,
    *,
    tilts_deg: Sequence[float] = DEFAULT_TILTS_DEG,
    flips: bool = True,
    level: bool = False,
    rolls_deg: Sequence[float] = DEFAULT_ROLLS_DEG,
    yaws_deg: Sequence[float] = DEFAULT_YAWS_DEG,
    width: float | None = None,
) -> list[HandVariant]:
    """Every variant ``plan_grasp`` tries for ``arm``, in its order: each tilt (flipped too,
    with ``flips``), then each roll at the first tilt, then each yaw that ``width`` allows
    (``yaw_fits``) at the first tilt."""
    base = [v for v in grasp_variants(T_robot_grasp, tilts_deg, level=level) if flips or not v[1]]
    out = [HandVariant(T, f, t) for T, f, t in base]
    first = [v for v in base if v[2] == base[0][2]] if base else []
    for roll in rolls_deg:
        R_roll = turn_about_x(thumb_down_roll(kinematics, arm, roll))
        out += [
            HandVariant(
                SE3.from_rotation_and_translation(T.rotation() @ R_roll, T.translation), f, t, roll
            )
            for T, f, t in first
        ]
    for yaw in (y for y in yaws_deg if yaw_fits(width, y)):
        R_yaw = turn_about_z(yaw)
        out += [
            HandVariant(
                SE3.from_rotation_and_translation(R_yaw @ T.rotation(), T.translation),
                f,
                t,
                yaw_deg=yaw,
            )
            for T, f, t in first
        ]
    return out
