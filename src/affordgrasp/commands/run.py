"""``affordgrasp run``: one episode of the paper's protocol in the simulated cell."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from affordgrasp.commands._args import seed
from affordgrasp.commands.extract import write_json_atomic
from affordgrasp.experiments import MODES, GraspRecord, Look, run_episode
from affordgrasp.selection import is_executable, policy_names


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "run",
        help="clear a box in the simulated cell and judge every grasp execution",
        description="Build a seeded cell, then look, decide (the operator in the manual and "
        "semi-autonomous modes, the policy in the autonomous one), execute and judge until the "
        "box is empty, 10 grasps failed, 10 minutes of simulated time passed, the operator "
        "stops or no reachable affordance remains.",
    )
    p.add_argument(
        "--mode",
        choices=MODES,
        default="autonomous",
        help="operational mode of the first decision (the operator may switch): manual (a line "
        "on the camera image), semi-autonomous (an affordance by id) or autonomous (default)",
    )
    p.add_argument(
        "--operator",
        choices=("scripted", "terminal", "policy"),
        default=None,
        help="who decides: scripted (default for manual and semi-autonomous: a scripted "
        "operator that reads the simulator's ground truth as a person reads the scene), "
        "terminal (you, at this terminal), policy (default for autonomous: no operator)",
    )
    p.add_argument(
        "--looks",
        metavar="DIR",
        default=None,
        help="where the terminal operator's pictures of each look go (default: next to --out)",
    )
    p.add_argument("--seed", type=seed, required=True, help="same seed, same episode")
    p.add_argument("--objects", nargs="+", metavar="FILE", default=[], help="OBJ/STL/URDF")
    p.add_argument(
        "--policy",
        default="clearance",
        help=f"selection policy: {', '.join(policy_names())} (default clearance)",
    )
    p.add_argument("--n-objects", type=int, default=6, help="objects in the box (default 6)")
    p.add_argument(
        "--object-set",
        choices=("full", "paper"),
        default="full",
        help="generated kinds: full (default: every kind) or paper (pipes, elbows, tees, "
        "cable canals, as in the paper's experiments)",
    )
    p.add_argument(
        "--mobile",
        action="store_true",
        help="beyond the paper: the platform drives, and a grasp no arm takes from where it "
        "stands is taken from another stance",
    )
    p.add_argument("--out", required=True, metavar="RESULT.json", help="episode result")
    p.set_defaults(func=run)


def _print_grasp(r: GraspRecord) -> None:
    x, y, z = r.affordance["position"]
    where = f" from stance ({r.stance[0]:+.2f}, {r.stance[1]:+.2f}) m" if r.stance else ""
    what = f"placed {', '.join(r.objects_placed)}" if r.success else f"failed: {r.reason}"
    print(
        f"grasp {r.index + 1:2d}  {r.mode:15s}  {r.arm:5s} at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m"
        f"{where}  "
        f"{'success' if r.success else 'FAILURE':7s}  {what}  "
        f"(phase {r.phase_reached}, {r.duration_s:.1f} s, t = {r.sim_time_s:.0f} s)",
        flush=True,
    )


def _print_pull(p: dict[str, object]) -> None:
    x, y, z = (float(v) for v in p["contact"])  # type: ignore[attr-defined]
    gap = float(p["wall_distance"])  # type: ignore[arg-type]
    detail = f": {p['robot_detail']}" if p.get("robot_detail") else ""
    tool = p.get("tool", "palm")
    print(
        f"pull      {p['arm']!s:5s} at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m  away from a wall "
        f"with the {tool} "
        f"({gap * 100:.0f} cm from it)  {p['outcome']}{detail}",
        flush=True,
    )


def _print_look(look: Look) -> None:
    labelled = [a for a in look.affordances if a.labels is not None]
    green = sum(is_executable(a) for a in labelled)
    print(
        f"  looked: {len(look.affordances)} affordances, {len(labelled)} labelled (in the "
        f"policy's order), {green} reachable and collision-free",
        file=sys.stderr,
        flush=True,
    )


def run(args: argparse.Namespace) -> int:
    from affordgrasp.experiments import EpisodeConfig

    operator: Any = args.operator or "default"
    if operator == "terminal":
        from affordgrasp.commands._terminal import TerminalOperator

        looks = Path(args.looks) if args.looks else Path(args.out).parent / "looks"
        terminal = TerminalOperator(pictures=looks)

        def operator(cell: object, seed: int) -> TerminalOperator:
            return terminal

    print(
        f"episode: seed {args.seed}, mode {args.mode}, policy {args.policy}, operator "
        f"{args.operator or ('policy' if args.mode == 'autonomous' else 'scripted')}",
        flush=True,
    )
    result = run_episode(
        seed=args.seed,
        mode=args.mode,
        policy=args.policy,
        operator=operator,
        objects=args.objects,
        config=EpisodeConfig(
            n_objects=args.n_objects, object_set=args.object_set, mobile=args.mobile
        ),
        on_grasp=_print_grasp,
        on_look=_print_look,
        on_pull=_print_pull,
    )
    write_json_atomic(args.out, result.to_dict())
    rate = result.successful_grasps / max(result.grasp_executions, 1)
    print(
        f"cleared {result.objects_cleared}/{result.objects_total} objects with "
        f"{result.grasp_executions} grasp executions ({rate:.0%} successful)"
        + (f" and {len(result.pulls)} pulls" if result.pulls else "")
        + "; "
        f"{result.sim_time_s:.0f} s simulated, {result.wall_time_s:.0f} s wall"
        + (f"; canceled: {result.canceled}" if result.canceled else "")
    )
    for line in left_lines(result.to_dict()):
        print(line)
    print(f"result -> {args.out}")
    return 0


def left_lines(result: dict[str, object], most: int = 3) -> list[str]:
    """What the robot left and why, one line per seen segment (RESULT.json's ``left``)."""
    left = result.get("left") or []
    assert isinstance(left, list)
    lines = [f"left in the box, as the robot saw it ({len(left)} segments):"] if left else []
    for e in left:
        x, y, z = e["centre"]
        refusals = list(e["refusals"].items())[:most]
        why = "; ".join(f"{k} x{v}" for k, v in refusals)
        lines.append(
            f"  segment {e['segment']:2d} at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m, "
            f"{e['height_over_floor'] * 100:.1f} cm over the floor, {e['candidates']} "
            f"candidates: {why}"
        )
    if result.get("pull_note"):
        lines.append(f"  no pull followed: {result['pull_note']}")
    return lines
