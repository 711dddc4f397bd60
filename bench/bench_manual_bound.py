"""The manual mode's bound: what a line-drawing operator who knows where the hand fits clears.

The scripted manual operator (``experiments._operators.ScriptedOperator``) draws where a person
would, and the robot executes each line's grasp with no check first, as in the paper: what it
cannot plan fails as an execution. This script asks how much of the gap to the other modes is
the operator's and how much the line's: beside that operator it runs one that, before drawing,
tries lines over nine spots along the chosen object (the most room from the walls first) and
draws the first whose grasp the robot's own planner can take (``label_affordances`` with the
look's seen points, the arms at home), as if it had learnt the robot's reach perfectly. Both
draw the paper's line (the grasp closes across it); both take the robot's offered pulls, and
choose objects, alike. The second is a measuring device, not an operator to ship: it reads
the robot's self-model, which no person at the console has.

    python bench/bench_manual_bound.py [--seeds 25] [--first-seed 200] [--object-set paper]
        [--workers 2] [--out bench-results/manual-bound.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

OPERATORS = ("scripted", "knows the reach")


def reach_aware_operator(cell: Any, seed: int) -> Any:
    """A ``ScriptedOperator`` whose manual lines are tested with the robot's planner first."""
    from affordgrasp.affordances import manual_affordance
    from affordgrasp.errors import InputError
    from affordgrasp.execution import ArmKinematics, ExecutorConfig, label_affordances
    from affordgrasp.execution._seen import SeenObstacles
    from affordgrasp.experiments._operators import ScriptedOperator
    from affordgrasp.loop import Offer

    boxes = {"source": cell.source_box, "target": cell.target_box}
    kinematics = ArmKinematics(boxes)
    ex = ExecutorConfig()

    class KnowsTheReach(ScriptedOperator):
        def _draw(self, offer: Offer, uv: NDArray[np.float64], tries: int) -> NDArray[np.float64]:
            first = super()._draw(offer, uv, tries)
            seg = offer.segmentation
            if seg is None:
                return first
            centre = uv.mean(axis=0)
            _, _, vt = np.linalg.svd(uv - centre, full_matrices=False)
            along = (uv - centre) @ vt[0]
            extent = float(np.ptp(along))
            spots = [
                uv[int(np.argmin(np.abs(along - q)))]
                for q in np.quantile(along, np.linspace(0.1, 0.9, 9))
            ]
            room = self._room(offer, np.array(spots))
            obstacles = SeenObstacles(seg.cloud.points, seg.labels)
            for k in np.argsort(-room, kind="stable"):
                ends = self._line_through(uv, spots[k], extent, vt[0])
                try:
                    a = manual_affordance(
                        offer.cloud_robot, ends, box=boxes["source"], segmentation=seg
                    )
                except InputError:
                    continue
                (labelled,) = label_affordances(
                    [a],
                    kinematics,
                    q_current={arm: kinematics.home(arm) for arm in ("right", "left")},
                    prepose_offset=ex.prepose_offset,
                    obstacles=obstacles,
                    target_box=boxes["target"],
                    lift_height=ex.lift_height,
                    park_other=ex.park_other_arm,
                )
                if labelled.labels is not None and labelled.labels.feasible:
                    return ends
            return first

    return KnowsTheReach(cell, seed=seed)


def run(task: tuple[str, int, str]) -> tuple[str, int, dict[str, Any]]:
    operator, seed, object_set = task
    from affordgrasp.experiments import EpisodeConfig, run_episode

    r = run_episode(
        seed=seed,
        mode="manual",
        config=EpisodeConfig(object_set=object_set),
        operator="scripted" if operator == "scripted" else reach_aware_operator,
    )
    return operator, seed, r.to_dict()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=25)
    ap.add_argument("--first-seed", type=int, default=200)
    ap.add_argument("--object-set", choices=("paper", "full"), default="paper")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", type=Path, help="write every episode's RESULT record here (JSON)")
    args = ap.parse_args(argv)
    if args.seeds < 1 or args.workers < 1 or args.first_seed < 0:
        ap.error("--seeds and --workers must be >= 1, --first-seed >= 0")
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    tasks = [(o, s, args.object_set) for s in seeds for o in OPERATORS]
    rows: dict[str, list[dict[str, Any]]] = {o: [] for o in OPERATORS}
    with ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(run, t) for t in tasks]
        for done, f in enumerate(as_completed(futures), 1):
            operator, seed, r = f.result()
            rows[operator].append(r)
            print(
                f"[{done:3d}/{len(tasks)}] {operator:16s} seed {seed:3d}: cleared "
                f"{r['objects_cleared']}/{r['objects_total']}, "
                f"{r['successful_grasps']}/{r['grasp_executions']} successful",
                file=sys.stderr,
                flush=True,
            )
    print(f"manual mode, {args.object_set} set, seeds {seeds.start}-{seeds.stop - 1}")
    print(f"{'operator':18s} {'executions':>10s} {'successful':>14s} {'cleared':>14s}")
    for o in OPERATORS:
        ex = sum(r["grasp_executions"] for r in rows[o])
        ok = sum(r["successful_grasps"] for r in rows[o])
        cl = sum(r["objects_cleared"] for r in rows[o])
        total = sum(r["objects_total"] for r in rows[o])
        print(
            f"{o:18s} {ex:10d} {ok:6d} ({ok / max(ex, 1):4.0%}) {cl:6d}/{total} "
            f"({cl / max(total, 1):4.0%})"
        )
    for o in OPERATORS:
        reasons = Counter(g["reason"] for r in rows[o] for g in r["grasps"] if not g["success"])
        stops = Counter(r["canceled"] for r in rows[o] if r["canceled"])
        print(f"{o}: failures {dict(reasons.most_common())}; stopped {dict(stops.most_common())}")
    if args.out is not None:
        tmp = args.out.with_suffix(".tmp")
        tmp.write_text(json.dumps({o: sorted(rows[o], key=lambda r: r["seed"]) for o in rows}))
        tmp.replace(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
