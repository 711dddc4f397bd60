from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any


@dataclass(frozen=True)
class GraspRecord:
    """One grasp execution of an episode, as the referee judged it.

    Attributes:
        index: 0-based attempt number in the episode.
        affordance: The executed affordance (``GraspAffordance.to_dict``).
        arm: "right" or "left".
        success: The referee's verdict: the object ended up in the target box.
        reason: Failure reason (see ``FAILURE_REASONS``), None on success.
        objects_placed: Names of objects that arrived in the target box.
        phase_reached: Last phase of the execution state machine that was entered.
        sim_time_s: Simulated time at the end of the execution, s.
        duration_s: Simulated duration of the execution, s.
        robot_detail: The robot's own account of a failed or rough execution (what its
            sensors told it, e.g. the wrist force that stopped a move), None when all went well.
        held_reach: How far the held object reached below and beside the hand, m, as the
            camera saw it after the lift (``ExecutionReport.held_reach``); None when not seen.
        stance: [x, y, yaw] (m, m, rad, odometry frame) of the platform when the grasp was
            taken from another stance than the start one, else None; the affordance's
            ``labels`` are then in that platform's frame.
        mode: The operational mode it was decided in.
        by: Who chose it: "policy", "operator" (an affordance by id) or "line" (a manual line).
    """

    index: int
    affordance: dict[str, Any]
    arm: str
    success: bool
    reason: str | None
    objects_placed: tuple[str, ...]
    phase_reached: str
    sim_time_s: float
    duration_s: float
    robot_detail: str | None = None
    held_reach: tuple[float, float] | None = None
    stance: list[float] | None = None
    mode: str = "autonomous"
    by: str = "policy"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        if self.held_reach is not None:
            d["held_reach"] = [round(v, 4) for v in self.held_reach]
        d["outcome"] = "success" if self.success else "failure"
        d["objects_placed"] = list(self.objects_placed)
        if self.stance is None:
            del d["stance"]
        return d


@dataclass(frozen=True)
class EpisodeResult:
    """One episode of the paper's protocol: clear a box of its objects.

    Attributes mirror RESULT.json; ``canceled`` is None when the box was cleared, else why the
    episode stopped (10 failed grasps, 10 min of simulated time, no reachable affordance, or
    only flat parts beyond the hand left: ``ONLY_FLAT_PARTS``).
    ``pulls`` lists the objects pulled away from a wall (beyond the paper; not grasp executions).
    ``left``: when objects remain, each segment of the robot's last look with the refusals of
    its grasp candidates (``what_is_left``); ``pull_note`` says why no pull followed when the
    episode ended with no reachable affordance. ``mode`` is the mode the episode started in;
    ``events`` is the operator's log (``LoopEvent.to_dict``: choices, lines, clears, switches,
    stops, aborts, refusals, executions and pulls, with their times).
    """

    mode: str
    seed: int
    policy: str
    objects_total: int
    objects_cleared: int
    grasp_executions: int
    successful_grasps: int
    failed_grasps: int
    sim_time_s: float
    wall_time_s: float
    canceled: str | None
    grasps: list[GraspRecord] = field(default_factory=list)
    objects: list[dict[str, Any]] = field(default_factory=list)
    pulls: list[dict[str, Any]] = field(default_factory=list)
    left: list[dict[str, Any]] = field(default_factory=list)
    pull_note: str | None = None
    object_set: str = "full"
    events: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "seed": self.seed,
            "policy": self.policy,
            "object_set": self.object_set,
            "objects_total": self.objects_total,
            "objects_cleared": self.objects_cleared,
            "grasp_executions": self.grasp_executions,
            "successful_grasps": self.successful_grasps,
            "failed_grasps": self.failed_grasps,
            "sim_time_s": round(self.sim_time_s, 3),
            "wall_time_s": round(self.wall_time_s, 3),
            "canceled": self.canceled,
            "grasps": [g.to_dict() for g in self.grasps],
            "objects": self.objects,
            "pulls": self.pulls,
            "left": self.left,
            "pull_note": self.pull_note,
            "events": self.events,
        }
