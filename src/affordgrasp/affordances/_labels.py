from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.robot import ARMS, Arm

# Joints of one ARMAR-6 arm, shoulder to wrist.
ARM_JOINTS = 8

# Decimals kept of the TCP pose (quaternion, m) and the joint positions (rad): what the JSON has
# always carried, so that labels read back from a file equal the labels written.
DECIMALS = 6


def _rounded(values: Iterable[Any] | None, n: int, what: str) -> tuple[float, ...] | None:
    if values is None:
        return None
    out = tuple(round(float(v), DECIMALS) for v in values)
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise InputError(f"FeasibilityLabels.{what} needs {n} finite numbers, got {out!r}")
    return out


@dataclass(frozen=True)
class FeasibilityLabels:
    """Whether and how the robot can take a grasp affordance, from its self-model alone
    (``affordgrasp.execution.label_affordances`` makes them).

    Attributes:
        reachable: IK for grasp and pre-pose succeeds with some arm.
        collision_free: ... and at both solutions that arm collides with nothing known.
        arm: The arm to use, or None exactly when no arm is reachable.
        arms: Every arm for which the grasp is feasible (reachable and collision-free).
        reason: Why it is infeasible (per arm, "; "-joined); None exactly when it is feasible.
        flipped: The chosen arm's TCP is turned 180° about the approach axis.
        tilt_deg: ... turned about the TCP's y axis (palm width), degrees.
        roll_deg: ... rolled about the TCP's x axis (closing), thumb side down, degrees.
        yaw_deg: ... turned about the robot's vertical through the grasp centre, degrees; 0
            without an arm.
        tcp_wxyz_xyz: The chosen arm's TCP pose at the grasp, robot frame, 7 floats
            (quaternion ``wxyz``, then m); :attr:`T_robot_tcp` is the same as an ``SE3``.
        q_grasp: The chosen arm's (8,) joint positions at the grasp, rad.
        q_prepose: The chosen arm's (8,) joint positions at the pre-pose, rad.

    ``flipped`` to ``q_prepose`` describe the chosen arm: all given with ``arm``, all None
    without. The pose and the joint positions are rounded to 6 decimals (1 µm, 1 µrad) here, as
    JSON holds them.
    """

    reachable: bool
    collision_free: bool
    arm: Arm | None = None
    arms: tuple[Arm, ...] = ()
    reason: str | None = None
    flipped: bool | None = None
    tilt_deg: float | None = None
    roll_deg: float | None = None
    tcp_wxyz_xyz: tuple[float, ...] | None = None
    q_grasp: tuple[float, ...] | None = None
    q_prepose: tuple[float, ...] | None = None
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        arm, arms, free = self.arm, tuple(self.arms), bool(self.collision_free)
        if arm is not None and arm not in ARMS:
            raise InputError(f"FeasibilityLabels.arm must be one of {ARMS} or None, got {arm!r}")
        if any(a not in ARMS for a in arms) or len(set(arms)) != len(arms):
            raise InputError(f"FeasibilityLabels.arms must be distinct arms of {ARMS}: {arms!r}")
        if (arm is None) == bool(self.reachable):
            raise InputError(
                "FeasibilityLabels.arm must be given exactly when the grasp is reachable, got "
                f"arm={arm!r} with reachable={self.reachable}"
            )
        if free != bool(arms) or (free and arm not in arms):
            raise InputError(
                "FeasibilityLabels.arms must hold the chosen arm when collision_free and be empty "
                f"otherwise, got arms={arms!r}, arm={arm!r}, collision_free={free}"
            )
        if (self.reason is None) != free or self.reason == "":
            raise InputError(
                "FeasibilityLabels.reason must say why exactly when the grasp is not feasible, "
                f"got reason={self.reason!r} with collision_free={free}"
            )
        chosen = (
            self.flipped,
            self.tilt_deg,
            self.roll_deg,
            self.tcp_wxyz_xyz,
            self.q_grasp,
            self.q_prepose,
        )
        if any((v is None) != (arm is None) for v in chosen):
            raise InputError(
                "FeasibilityLabels.flipped, tilt_deg, roll_deg, tcp_wxyz_xyz, q_grasp and "
                "q_prepose describe the chosen arm: give all of them with an arm, none without"
            )
        tcp = _rounded(self.tcp_wxyz_xyz, 7, "tcp_wxyz_xyz")
        if tcp is not None:
            SE3(np.asarray(tcp))  # a valid pose (non-zero quaternion), or InputError
        set_ = object.__setattr__
        set_(self, "reachable", bool(self.reachable))
        set_(self, "collision_free", free)
        set_(self, "arms", arms)
        set_(self, "flipped", None if self.flipped is None else bool(self.flipped))
        set_(self, "tilt_deg", None if self.tilt_deg is None else float(self.tilt_deg))
        set_(self, "roll_deg", None if self.roll_deg is None else float(self.roll_deg))
        yaw = float(self.yaw_deg)
        if not math.isfinite(yaw) or (arm is None and yaw != 0.0):
            raise InputError(
                f"FeasibilityLabels.yaw_deg must be finite, and 0 without an arm, got {yaw!r}"
            )
        set_(self, "yaw_deg", yaw)
        set_(self, "tcp_wxyz_xyz", tcp)
        set_(self, "q_grasp", _rounded(self.q_grasp, ARM_JOINTS, "q_grasp"))
        set_(self, "q_prepose", _rounded(self.q_prepose, ARM_JOINTS, "q_prepose"))

    @property
    def feasible(self) -> bool:
        """Reachable and collision-free: some arm can take the grasp."""
        return self.reachable and self.collision_free

    @property
    def T_robot_tcp(self) -> SE3 | None:
        """The chosen arm's TCP pose at the grasp, robot frame; None without an arm."""
        return None if self.tcp_wxyz_xyz is None else SE3(np.asarray(self.tcp_wxyz_xyz))

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly: the fields as named above (tuples as lists), the chosen arm's six
        only with an arm."""
        d: dict[str, Any] = {
            "reachable": self.reachable,
            "collision_free": self.collision_free,
            "arm": self.arm,
            "arms": list(self.arms),
            "reason": self.reason,
        }
        if self.arm is not None:
            d["flipped"] = self.flipped
            d["tilt_deg"] = self.tilt_deg
            d["roll_deg"] = self.roll_deg
            d["yaw_deg"] = self.yaw_deg
            d["tcp_wxyz_xyz"] = list(self.tcp_wxyz_xyz or ())
            d["q_grasp"] = list(self.q_grasp or ())
            d["q_prepose"] = list(self.q_prepose or ())
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> FeasibilityLabels:
        """Read back what :meth:`to_dict` wrote."""
        missing = [k for k in ("reachable", "collision_free") if k not in d]
        if missing:
            raise InputError(f"feasibility labels need {missing}, got keys {sorted(d)}")
        return cls(
            reachable=d["reachable"],
            collision_free=d["collision_free"],
            arm=d.get("arm"),
            arms=tuple(d.get("arms", ())),
            reason=d.get("reason"),
            flipped=d.get("flipped"),
            tilt_deg=d.get("tilt_deg"),
            roll_deg=d.get("roll_deg"),
            tcp_wxyz_xyz=d.get("tcp_wxyz_xyz"),
            q_grasp=d.get("q_grasp"),
            q_prepose=d.get("q_prepose"),
            yaw_deg=d.get("yaw_deg", 0.0),
        )
