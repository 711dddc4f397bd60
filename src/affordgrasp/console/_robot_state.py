"""The robot's measured state for the console's view, sampled on the robot loop's thread.

:class:`RobotStateSampler` reads what any ``Robot`` reports of itself (``joint_positions``,
``base_pose``, ``time``: its encoders and odometry) and turns it into a ``RobotMessage``
when something moved beyond a millimetre or milliradian since the last one sent, reading
at most every ``interval_s`` of wall time (the link's rate, whatever the simulator's speed).
It must be called on the thread that drives the robot: a simulated robot's state is
MuJoCo's data, which the server's thread never reads. The robot is held weakly: whoever drives
it owns it, and frees it on its own thread when done (a simulated robot's camera renderer
must be freed on the thread that made its GL context).
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Callable
from typing import Protocol, runtime_checkable

from affordgrasp.console._messages import RobotMessage
from affordgrasp.errors import InputError
from affordgrasp.robot import Robot

DECIMALS = 4  # values sent to 0.1 mm / 0.1 mrad: well below what is told apart


@runtime_checkable
class TickingRobot(Protocol):
    """A robot that calls back after every control tick (``SimRobot.add_tick_callback``):
    its state is then sampled during motions the loop makes without asking its operator
    anything (a platform drive between stances, a look's burst of frames)."""

    def add_tick_callback(self, callback: Callable[[object], None]) -> Callable[[], None]: ...


class RobotStateSampler:
    """Samples ``robot``'s state into messages for the page.

    Args:
        robot: The robot whose encoders and odometry are read (held weakly: once it is gone,
            nothing more is sampled).
        interval_s: Least wall time between two readings, s (0.1: at most 10 messages/s).
        tolerance: A joint or base coordinate must move by more than this (m or rad) since
            the last message for a new one.
        clock: Wall clock, s (``time.monotonic``).

    Attributes:
        latest: The last message made, or None before the first.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        interval_s: float = 0.1,
        tolerance: float = 1e-3,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not (interval_s >= 0 and tolerance > 0):
            raise InputError(
                f"need interval_s >= 0 and tolerance > 0, got {interval_s} s and {tolerance}"
            )
        self._robot = weakref.ref(robot)
        self.interval_s = float(interval_s)
        self.tolerance = float(tolerance)
        self._clock = clock
        self._read_at = -math.inf
        self.latest: RobotMessage | None = None

    def __repr__(self) -> str:
        return f"RobotStateSampler(interval_s={self.interval_s}, tolerance={self.tolerance})"

    @property
    def robot(self) -> Robot | None:
        """The robot, or None once whoever drove it let it go."""
        return self._robot()

    def sample(self, *, force: bool = False) -> RobotMessage | None:
        """A new message when the robot moved since the last one, else None. Reads the robot
        only when ``interval_s`` has passed since the last reading, or when ``force``d (before
        the loop blocks: the pose it rests in must reach the page)."""
        robot = self.robot
        now = self._clock()
        if robot is None or (not force and now - self._read_at < self.interval_s):
            return None
        self._read_at = now
        joints = robot.joint_positions()
        T = robot.base_pose()
        R = T.rotation()
        x, y = float(T.translation[0]), float(T.translation[1])
        base = (x, y, math.atan2(float(R[1, 0]), float(R[0, 0])))
        last = self.latest
        if last is not None and not self._moved(last, base, joints):
            return None
        self.latest = RobotMessage(
            t=round(robot.time(), 3),
            base=(round(base[0], DECIMALS), round(base[1], DECIMALS), round(base[2], DECIMALS)),
            joints={name: round(float(v), DECIMALS) for name, v in joints.items()},
        )
        return self.latest

    def _moved(
        self, last: RobotMessage, base: tuple[float, float, float], joints: dict[str, float]
    ) -> bool:
        tol = self.tolerance
        yaw = math.remainder(base[2] - last.base[2], math.tau)
        if abs(base[0] - last.base[0]) > tol or abs(base[1] - last.base[1]) > tol:
            return True
        if abs(yaw) > tol or joints.keys() != last.joints.keys():
            return True
        return any(abs(v - last.joints[k]) > tol for k, v in joints.items())
