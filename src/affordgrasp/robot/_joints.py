"""ARMAR-6's body joints by the names its URDF gives them (the ``armar`` package's), the names
``Robot.joint_positions`` reports them by.

The package's URDF welds the neck; the head's pan and tilt joints are ours (the simulator
adds them, and so does the console's model of the robot), named in the URDF's manner. The
URDF's arm ``r0`` is the left arm (it hangs at +y, the robot's left), ``r1`` the right arm.
"""

from __future__ import annotations

from affordgrasp.errors import InputError

# The arm's links in the URDF, shoulder to wrist: joint k moves link k.
URDF_ARM_LINKS: tuple[str, ...] = ("t12", "t23", "t34", "t45", "t56", "t67", "t78", "t8")
URDF_ARM_SUFFIX: dict[str, str] = {"left": "r0", "right": "r1"}

TORSO_JOINT = "torso_joint"  # prismatic, m: 0 up, -0.365 down
HEAD_JOINTS: tuple[str, str] = ("head_pan_joint", "head_tilt_joint")  # rad
HEAD_PAN_RANGE = (-1.2, 1.2)  # rad, + turns left
HEAD_TILT_RANGE = (-0.5, 0.9)  # rad, + looks down


def urdf_arm_joints(arm: str) -> tuple[str, ...]:
    """The 8 joints of ``arm`` ("right" or "left"), shoulder to wrist, by their URDF names."""
    if arm not in URDF_ARM_SUFFIX:
        raise InputError(f"arm must be 'right' or 'left', got {arm!r}")
    r = URDF_ARM_SUFFIX[arm]
    return tuple(f"arm_{link}_joint_{r}" for link in URDF_ARM_LINKS)


# Every joint ``Robot.joint_positions`` reports: torso, head, right arm, left arm.
BODY_JOINTS: tuple[str, ...] = (
    TORSO_JOINT,
    *HEAD_JOINTS,
    *urdf_arm_joints("right"),
    *urdf_arm_joints("left"),
)
