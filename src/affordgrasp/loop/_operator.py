"""The operator of the robot loop: what it is shown, what it may decide, and its log.

The loop asks its :class:`Operator` for each decision in the manual and semi-autonomous modes
(paper steps II and IV) and lets a selection policy decide in the autonomous mode (step V),
where the operator may still switch modes or stop between decisions. In every mode the operator
can abort an execution in any phase: the loop polls :meth:`Operator.should_abort` every control
tick. A scripted operator, a person at a terminal and the browser console are each one
operator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol, get_args

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances import GraspAffordance, PullAffordance
from affordgrasp.errors import InputError
from affordgrasp.io import PointCloud, SceneSpec
from affordgrasp.perception import Segmentation
from affordgrasp.robot import CameraFrame

Mode = Literal["manual", "semi-autonomous", "autonomous"]
MODES: tuple[Mode, ...] = get_args(Mode)


def check_mode(mode: str) -> Mode:
    """``mode`` if it is one of ``MODES``, else an ``InputError`` that lists them."""
    if mode not in MODES:
        raise InputError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")
    return mode


@dataclass(frozen=True)
class Choose:
    """Semi-autonomous (step IV): execute the offered affordance with this ``id``; in the
    manual and semi-autonomous modes, also an offered pull (``Offer.pulls``)."""

    id: int


@dataclass(frozen=True)
class DrawLine:
    """Manual (step II): the line the operator drew on the look's camera image, (K, 2) (u, v)
    pixels; the points under it give one grasp, executed without a feasibility check."""

    uv: tuple[tuple[float, float], ...]

    @classmethod
    def of(cls, uv: Sequence[Sequence[float]] | NDArray[np.float64]) -> DrawLine:
        return cls(tuple((float(u), float(v)) for u, v in np.asarray(uv, dtype=np.float64)))


@dataclass(frozen=True)
class Clear:
    """Forget every offered affordance and wait for fresh ones from new frames."""


@dataclass(frozen=True)
class SwitchMode:
    """Go on in ``mode`` from the next decision."""

    mode: Mode


@dataclass(frozen=True)
class Stop:
    """End the episode here: the operator leaves the rest of the box."""

    reason: str = "the operator stopped"


Decision = Choose | DrawLine | Clear | SwitchMode | Stop


@dataclass(frozen=True)
class PullOffer:
    """A pull the robot can make (beyond the paper), offered to the operator by ``id``: press
    on an object lying against a wall and drag it away (``PullAffordance``), with ``arm``."""

    id: int
    pull: PullAffordance
    arm: str


@dataclass(frozen=True)
class Offer:
    """What the operator is shown at one decision: the look and its affordances.

    Attributes:
        look: The look's number in the episode (0 first).
        mode: The mode the decision is asked in.
        affordances: The look's grasp affordances, with ids unique in the episode (an id of an
            earlier look is stale). Labelled (green or red, with the arm) in the semi-autonomous
            mode; in the autonomous mode only as far as the policy's order needed; unlabelled
            in the manual mode.
        segmentation: The segmented cloud, robot frame, if any.
        frame: The last camera frame of the look (its colour image, intrinsics and pose).
        cloud_robot: That frame's points in the robot frame, with their pixels (for a line).
        scene: Camera and known box (for drawing the hands on the image).
        chosen: In the autonomous mode, what the policy takes (None: nothing it accepts).
        pulls: Beyond the paper, in the manual mode always and in the semi-autonomous mode
            when no affordance is green: the pull the robot would make next, if it can, to
            choose by its id like an affordance.
    """

    look: int
    mode: Mode
    affordances: tuple[GraspAffordance, ...]
    segmentation: Segmentation | None
    frame: CameraFrame
    cloud_robot: PointCloud
    scene: SceneSpec
    chosen: GraspAffordance | None = None
    pulls: tuple[PullOffer, ...] = ()

    def by_id(self, id_: int) -> GraspAffordance | None:
        return next((a for a in self.affordances if a.id == id_), None)


@dataclass(frozen=True)
class LoopEvent:
    """One entry of the operator's log.

    Attributes:
        t: Robot time since the loop started, s.
        kind: "look", "choose", "line", "clear", "switch", "stop", "abort", "refused",
            "execution" or "pull"; and "phase", each phase of an execution as it is entered,
            which the operator is told but the log does not keep.
        mode: The mode at the time.
        detail: What it was, in words.
        wall: Wall-clock time of the event (``time.time()``), s.
        outcome: An execution's or pull's outcome in the robot's own account ("placed",
            "pulled", "failed" or "aborted"); None for the other kinds.
    """

    t: float
    kind: str
    mode: Mode
    detail: str
    wall: float
    outcome: str | None = None

    def to_dict(self) -> dict[str, object]:
        out: dict[str, object] = {
            "t": round(self.t, 3),
            "kind": self.kind,
            "mode": self.mode,
            "detail": self.detail,
            "wall": round(self.wall, 3),
        }
        if self.outcome is not None:
            out["outcome"] = self.outcome
        return out


Refusal = Literal["unknown", "stale", "red", "line", "mode"]


class Operator(Protocol):
    """Who decides in the manual and semi-autonomous modes, and may abort in any.

    ``decide`` is asked in the manual mode (answer with a :class:`DrawLine`) and the
    semi-autonomous mode (a :class:`Choose`); either may also :class:`Clear`, switch modes or
    :class:`Stop`. ``interrupt`` is polled before each decision of the autonomous mode: None
    lets the policy decide. ``should_abort`` is polled every control tick of an execution.
    ``notify`` hears every event of the log as it happens (refusals included, with why).
    """

    def decide(self, offer: Offer) -> Decision: ...

    def interrupt(self, offer: Offer) -> SwitchMode | Stop | None: ...

    def should_abort(self) -> bool: ...

    def notify(self, event: LoopEvent) -> None: ...


class PolicyOperator:
    """The operator of a fully autonomous run: it never interrupts nor aborts, and is not asked
    to decide (the loop's policy does). Asked anyway, in another mode, it stops."""

    def decide(self, offer: Offer) -> Decision:
        return Stop(f"no operator to decide in the {offer.mode} mode")

    def interrupt(self, offer: Offer) -> SwitchMode | Stop | None:
        return None

    def should_abort(self) -> bool:
        return False

    def notify(self, event: LoopEvent) -> None:
        return None
