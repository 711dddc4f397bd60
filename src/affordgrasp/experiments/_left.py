"""What is left in the box when an episode stops, and why the robot left it.

For each segment of the robot's last look: where it is, how high it stands over the floor, and
how its grasp candidates were refused, counted by kind of refusal (the policy skipped it, or the
feasibility labels found it unreachable or colliding, naming what hits what). Built from the
robot's own view only (its segmentation, labels and policy), never from ground truth: a reader
sees at a glance what stopped the robot.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from affordgrasp.affordances import GraspAffordance
from affordgrasp.geometry import BoxSpec
from affordgrasp.loop._loop import ONLY_FLAT_PARTS
from affordgrasp.perception import Segmentation
from affordgrasp.selection import is_executable, only_flat_parts

__all__ = ["NO_AFFORDANCE", "ONLY_FLAT_PARTS", "only_flat_parts", "refusal_kinds", "what_is_left"]

NO_AFFORDANCE = "no grasp affordance was found on it"

_PER_ARM = re.compile(r"(?:^|; )(?:right|left): ")
_NOISE = (
    (re.compile(r"\s*\([^)]*\)"), ""),  # distances and tolerances in parentheses
    (re.compile(r": best has .*"), ""),  # the IK's residual
    (re.compile(r",? -?[\d.]+ cm above the grasp"), ""),
    (re.compile(r"(?:right|left)_"), ""),  # which arm's geom: the arms are counted alike
    (re.compile(r"/collision\d+"), ""),
    (re.compile(r"known/[^/\s]+/"), ""),
    (re.compile(r"\b(?:right|left) arm\b"), "arm"),
    (re.compile(r"\b\d+(?:\.\d+)?\b ?"), ""),  # counts such as "hits 12 seen points"
)


def refusal_kinds(reason: str | None) -> set[str]:
    """The kinds of refusal in a label's ``reason`` ("right: ...; left: ..."): each clause of
    each arm, without numbers or arm names, the two arms' alike counted once, e.g.
    {"no IK solution for the arm", "hand: flange vs wall_back"}."""
    if not reason:
        return {"refused, with no reason given"}
    out = set()
    for part in _PER_ARM.split(reason):
        for clause in part.split("; "):
            text = clause.strip()
            for pattern, repl in _NOISE:
                text = pattern.sub(repl, text)
            if text:
                out.add(" ".join(text.split()))
    return out


def what_is_left(
    affordances: Sequence[GraspAffordance],
    skipped: Sequence[tuple[GraspAffordance, str]],
    segmentation: Segmentation | None,
    box: BoxSpec,
) -> list[dict[str, Any]]:
    """One record per seen segment, largest first (JSON-friendly).

    Args:
        affordances: The last look's affordances, labelled where the episode labelled them.
        skipped: The policy's ``skipped(...)`` pairs for that look: affordances it ranked out,
            each with why.
        segmentation: The last look's segmentation (robot frame).
        box: The source box (heights are measured from its floor).

    Each record: ``segment``, ``centre`` [m], ``height_over_floor`` (95th percentile of its
    points, m), ``points``, ``candidates`` (its affordances) and ``refusals``, the count of each
    kind of refusal among them, most common first ("policy: ..." for what the policy skipped).
    """
    if segmentation is None or not len(segmentation.labels):
        return []
    pts = segmentation.cloud.points
    why_skipped = {id(a): w for a, w in skipped}
    by_segment: dict[int, list[GraspAffordance]] = {}
    for a in affordances:
        by_segment.setdefault(int(a.segment), []).append(a)
    out: list[dict[str, Any]] = []
    for k, idx in enumerate(segmentation.segment_indices()):
        if not len(idx):
            continue
        counts: Counter[str] = Counter()
        mine = by_segment.get(k, [])
        for a in mine:
            if id(a) in why_skipped:
                counts[f"policy: {why_skipped[id(a)]}"] += 1
            elif a.labels is None:
                counts["not labelled"] += 1
            elif is_executable(a):
                counts["feasible, not taken"] += 1
            else:
                counts.update(sorted(refusal_kinds(a.labels.reason)))
        if not mine:
            counts[NO_AFFORDANCE] += 1
        seg_pts = pts[idx]
        out.append(
            {
                "segment": k,
                "centre": [round(float(v), 4) for v in seg_pts.mean(axis=0)],
                "height_over_floor": round(
                    float(np.percentile(seg_pts[:, 2], 95)) - box.floor_z, 4
                ),
                "points": len(idx),
                "candidates": len(mine),
                "refusals": dict(counts.most_common()),
            }
        )
    out.sort(key=lambda r: -int(r["points"]))
    return out
