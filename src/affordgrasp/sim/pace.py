"""Simulated time at the wall clock's pace, for a person watching or commanding the cell.

The simulator steps as fast as the machine allows: on these machines a grasp that takes 15 s
of robot time is over in 2 s. That suits campaigns, not an operator, who must see the arm move
as a real robot's would and have time to abort it. :class:`Pacer`, added as a tick callback of
a ``SimRobot``, sleeps after a control tick that ran ahead of ``speed`` times the wall clock.

While the simulation is held (the robot waits for the operator's decision, or renders a look
slower than real time) simulated time falls behind; then the pacer starts again from where
both clocks are instead of letting the simulation rush to catch up.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

from affordgrasp.errors import InputError


class _Timed(Protocol):
    def time(self) -> float: ...


class Pacer:
    """Keeps a robot's simulated time at most ``speed`` times the wall clock's.

    Args:
        speed: Simulated seconds per wall second (1: real time; 2: twice as fast).
        slack_s: Simulated time behind the pace by more than this (wall s) is not caught up.
        clock: Wall clock, s.
        sleep: How to wait, s.

    Use: ``robot.add_tick_callback(Pacer(1.0))``.
    """

    def __init__(
        self,
        speed: float = 1.0,
        *,
        slack_s: float = 0.1,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not (speed > 0 and speed < float("inf")):
            raise InputError(f"speed must be a positive number of simulated s per s, got {speed}")
        if not slack_s >= 0:
            raise InputError(f"slack_s must be >= 0 s, got {slack_s}")
        self.speed = float(speed)
        self.slack_s = float(slack_s)
        self._clock, self._sleep = clock, sleep
        self._anchor: tuple[float, float] | None = None  # (wall, simulated) at the start

    def __repr__(self) -> str:
        return f"Pacer(speed={self.speed})"

    def __call__(self, robot: _Timed) -> None:
        now, t = self._clock(), robot.time()
        if self._anchor is None:
            self._anchor = (now, t)
            return
        wall0, t0 = self._anchor
        ahead = (t - t0) / self.speed - (now - wall0)
        if ahead > 0:
            self._sleep(ahead)
        elif ahead < -self.slack_s:  # held meanwhile: go on from here, not faster
            self._anchor = (now, t)
