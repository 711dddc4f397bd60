"""A campaign of episodes of the paper's protocol, summarised in the shape of its Fig. 4.

Runs N seeded episodes (seeds 0..N-1, or from --first-seed) for each selection policy and object
set on the same seeds, in parallel worker processes, and prints per object set and policy: grasp
executions, successes and failures (totals and %), objects cleared, mean ± std per episode, wall
time per episode, failure reasons, what stopped the robot (the refusals named in RESULT.json's
``left``), the paper's own rows, and the targets of issue 13 for the best policy:

- objects cleared >= 97% of the paper set (pipes, elbows, tees, cable canals) and >= 90% of the
  full set;
- successful executions >= 85%;
- fewer than 1 episode in 10 ends "no reachable affordance" with objects left;
- wall time per episode < 60 s (every episode, i.e. the maximum, one core each).

With ``--modes manual,semi-autonomous,autonomous`` the manual and semi-autonomous modes run
too, on the same seeds, each with the scripted operator (``experiments._operators``), and the
table has a row for each beside the paper's three.

Every finished episode is written to ``--out`` at once (atomically), so a campaign stopped early
still leaves its results; ``--report FILE`` prints the table again from such a file.

    python bench/bench_episodes.py [--seeds 25] [--first-seed 0]
        [--policies clearance thorough highest] [--object-sets full paper] [--n-objects 6]
        [--objects FILE ...] [--modes manual,semi-autonomous,autonomous] [--workers N]
        [--out bench-results/episodes.json]
    python bench/bench_episodes.py --report bench-results/episodes.json
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import sys
import time
import traceback
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

POLICY_LABELS = {"clearance": "clearance (ours)", "highest": "highest (paper heuristic)"}
TARGET_CLEARED = {"paper": 0.97, "full": 0.90}
TARGET_SUCCESS = 0.85
TARGET_GAVE_UP = 0.10  # share of episodes ending "no reachable affordance" with objects left
TARGET_WALL_S = 60.0
# RESULT.json's ``canceled`` when only flat parts beyond the hand were left in view
# (affordgrasp.experiments.ONLY_FLAT_PARTS; not imported here, which would load MuJoCo).
ONLY_FLAT_PARTS = "only flat parts beyond the hand are left"


@dataclass(frozen=True)
class Task:
    """One episode to run: a policy on a seed, with the campaign's objects and episode size."""

    policy: str
    seed: int
    n_objects: int
    objects: tuple[str, ...] = ()
    object_set: str = "full"
    mobile: bool = False  # the platform drives; other stances are tried (EpisodeConfig.mobile)
    stances: bool = True  # with mobile: False keeps to the start stance (a baseline)
    mode: str = "autonomous"  # manual and semi-autonomous: with the scripted operator


def run_task(task: Task) -> dict[str, Any]:
    """Run one episode in this process; any exception becomes an error record, never a raise.

    Returns ``{"ok": True, "result": EpisodeResult.to_dict()}`` or
    ``{"ok": False, "error": error_record(...)}``.
    """
    try:
        from affordgrasp.execution._stance import DEFAULT_STANCES
        from affordgrasp.experiments import EpisodeConfig, run_episode

        config = EpisodeConfig(
            n_objects=task.n_objects,
            object_set=task.object_set,
            mobile=task.mobile,
            stances=DEFAULT_STANCES if task.stances else DEFAULT_STANCES[:1],
        )
        result = run_episode(
            seed=task.seed, mode=task.mode, policy=task.policy, objects=task.objects, config=config
        )
        return {"ok": True, "result": result.to_dict()}
    except Exception as exc:
        return {"ok": False, "error": error_record(task, exc, traceback.format_exc())}


def error_record(task: Task, exc: BaseException, tb: str) -> dict[str, Any]:
    """What the report needs about an episode that raised: where, what, and the last frames."""
    lines = [ln for ln in tb.strip().splitlines() if ln.strip()]
    return {
        "policy": task.policy,
        "mode": task.mode,
        "object_set": task.object_set,
        "seed": task.seed,
        "error": f"{type(exc).__name__}: {exc}",
        "traceback": lines[-8:],
    }


def row_name(policy: str, mode: str) -> str:
    """A row of the table: the policy of an autonomous episode, else the mode's scripted
    operator."""
    return policy if mode == "autonomous" else f"{mode} (scripted)"


def progress_line(done: int, total: int, task: Task, outcome: dict[str, Any]) -> str:
    head = (
        f"[{done:>{len(str(total))}}/{total}] {row_name(task.policy, task.mode):<10} "
        f"{task.object_set:<5} "
        f"seed {task.seed:>3}:"
    )
    if not outcome["ok"]:
        return f"{head} ERROR {outcome['error']['error']}"
    r = outcome["result"]
    stop = f", canceled: {r['canceled']}" if r["canceled"] else ""
    return (
        f"{head} cleared {r['objects_cleared']}/{r['objects_total']}, "
        f"success {r['successful_grasps']}/{r['grasp_executions']}, "
        f"sim {mmss(r['sim_time_s'])}, wall {r['wall_time_s']:.1f} s{stop}"
    )


def write_atomic(path: Path, doc: dict[str, Any]) -> None:
    """Write JSON so that a reader sees the old file or the new one, never half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    os.replace(tmp, path)


def run_campaign(
    tasks: Sequence[Task],
    *,
    workers: int,
    out: Path,
    meta: dict[str, Any],
    log: Any = sys.stdout,
) -> dict[str, Any]:
    """Run every task over a process pool, writing ``out`` after each finished episode.

    At most ``workers`` tasks are in flight, so when a worker dies (a crash in native code
    breaks the whole pool) the suspects are known: they are re-run one at a time, and the one
    that kills its process again is recorded as an error. The others carry on.

    Returns the campaign document: ``{"campaign": meta, "episodes": [...], "errors": [...]}``.
    """
    ctx = multiprocessing.get_context("spawn")  # no fork of a process that may hold EGL state
    episodes: list[dict[str, Any]] = []
    errors: list[dict[str, Any]] = []
    doc: dict[str, Any] = {
        "campaign": {**meta, "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "complete": False},
        "episodes": episodes,
        "errors": errors,
    }
    write_atomic(out, doc)
    queue = list(tasks)
    suspects: list[Task] = []
    done = 0

    def finish(task: Task, outcome: dict[str, Any]) -> None:
        nonlocal done
        done += 1
        (episodes if outcome["ok"] else errors).append(
            outcome["result"] if outcome["ok"] else outcome["error"]
        )
        episodes.sort(key=lambda r: (r.get("object_set", "full"), _row_of(r), r["seed"]))
        write_atomic(out, doc)
        print(progress_line(done, len(tasks), task, outcome), file=log, flush=True)

    def drain(pending: list[Task], n_workers: int, *, last_chance: bool) -> None:
        with ProcessPoolExecutor(n_workers, mp_context=ctx) as pool:
            running: dict[Future[dict[str, Any]], Task] = {}
            while pending or running:
                while pending and len(running) < n_workers:
                    task = pending.pop(0)
                    running[pool.submit(run_task, task)] = task
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in finished:
                    task = running.pop(fut)
                    try:
                        finish(task, fut.result())
                    except BrokenProcessPool as exc:
                        if not last_chance:
                            suspects.append(task)
                            continue
                        msg = "worker process died (crash in native code?)"
                        finish(task, {"ok": False, "error": error_record(task, exc, msg)})
                    except Exception as exc:  # e.g. a result that does not unpickle
                        tb = traceback.format_exc()
                        finish(task, {"ok": False, "error": error_record(task, exc, tb)})
                if suspects and not last_chance:
                    suspects.extend(running.values())  # in flight when the pool broke
                    return

    while queue:
        drain(queue, workers, last_chance=False)
        while suspects:
            drain([suspects.pop(0)], 1, last_chance=True)
    doc["campaign"]["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    doc["campaign"]["complete"] = True
    write_atomic(out, doc)
    return doc


@dataclass
class Summary:
    """Fig. 4 of the paper for one policy, over the episodes that ran to an end."""

    policy: str
    object_set: str
    episodes: int
    objects_total: int
    objects_cleared: int
    grasp_executions: int
    successful_grasps: int
    failed_grasps: int
    executions_per_episode: tuple[float, float]
    successes_per_episode: tuple[float, float]
    failures_per_episode: tuple[float, float]
    sim_time_per_episode_s: tuple[float, float]
    wall_time_median_s: float
    wall_time_max_s: float
    failure_reasons: Counter[str] = field(default_factory=Counter)
    canceled: Counter[str] = field(default_factory=Counter)
    pulls: Counter[str] = field(default_factory=Counter)
    gave_up: int = 0  # episodes ended "no reachable affordance" with objects left
    stopped_by: Counter[str] = field(default_factory=Counter)  # refusal kinds of what is left
    # The referee's kinds of the objects left when the robot stopped with only flat parts
    # beyond its hand in view: how often that judgement named a plate.
    flat_left: Counter[str] = field(default_factory=Counter)

    @property
    def success_rate(self) -> float:
        return self.successful_grasps / self.grasp_executions if self.grasp_executions else 0.0

    @property
    def cleared_rate(self) -> float:
        return self.objects_cleared / self.objects_total if self.objects_total else 0.0


def _row_of(r: dict[str, Any]) -> str:
    return row_name(r["policy"], r.get("mode", "autonomous"))


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (0 for fewer than two values)."""
    if not values:
        return 0.0, 0.0
    return statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else 0.0


def summarize(episodes: Sequence[dict[str, Any]]) -> dict[tuple[str, str], Summary]:
    """One Summary per (object set, policy), in the order they first appear."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in episodes:
        groups.setdefault((r.get("object_set", "full"), _row_of(r)), []).append(r)
    out = {}
    for (object_set, policy), rs in groups.items():
        walls = [r["wall_time_s"] for r in rs]
        stopped_by: Counter[str] = Counter()
        for r in rs:
            for e in r.get("left", []):
                stopped_by.update(e["refusals"])
        out[(object_set, policy)] = Summary(
            policy=policy,
            object_set=object_set,
            episodes=len(rs),
            objects_total=sum(r["objects_total"] for r in rs),
            objects_cleared=sum(r["objects_cleared"] for r in rs),
            grasp_executions=sum(r["grasp_executions"] for r in rs),
            successful_grasps=sum(r["successful_grasps"] for r in rs),
            failed_grasps=sum(r["failed_grasps"] for r in rs),
            executions_per_episode=mean_std([r["grasp_executions"] for r in rs]),
            successes_per_episode=mean_std([r["successful_grasps"] for r in rs]),
            failures_per_episode=mean_std([r["failed_grasps"] for r in rs]),
            sim_time_per_episode_s=mean_std([r["sim_time_s"] for r in rs]),
            wall_time_median_s=statistics.median(walls),
            wall_time_max_s=max(walls),
            failure_reasons=Counter(
                g["reason"] or "unknown" for r in rs for g in r["grasps"] if not g["success"]
            ),
            canceled=Counter(r["canceled"] for r in rs if r["canceled"]),
            pulls=Counter(
                f"{p.get('tool', 'palm')} {p['outcome']}" for r in rs for p in r.get("pulls", [])
            ),
            gave_up=sum(
                r["canceled"] == "no reachable affordance"
                and r["objects_cleared"] < r["objects_total"]
                for r in rs
            ),
            stopped_by=stopped_by,
            flat_left=Counter(
                Path(o["source"]).stem if "/" in o["source"] else o["source"]
                for r in rs
                if r["canceled"] == ONLY_FLAT_PARTS
                for o in r["objects"]
                if o["in_box"]
            ),
        )
    return out


def mmss(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 60}:{s % 60:02d}"


def best_policy(summaries: dict[tuple[str, str], Summary]) -> str | None:
    """The policy that clears the most objects over every object set; ties go to the higher
    success rate."""
    totals: dict[str, list[int]] = {}
    for s in summaries.values():
        if s.policy.endswith("(scripted)"):
            continue  # an operator's row, not a policy's
        t = totals.setdefault(s.policy, [0, 0, 0, 0])
        t[0] += s.objects_cleared
        t[1] += s.objects_total
        t[2] += s.successful_grasps
        t[3] += s.grasp_executions
    if not totals:
        return None
    return max(totals, key=lambda p: (totals[p][0] / max(totals[p][1], 1),
                                      totals[p][2] / max(totals[p][3], 1)))  # fmt: skip


# Fig. 4 of the paper (25 experiments of 6 objects on ARMAR-6): executions, successes, failures,
# objects cleared (= successes) of 150, mean ± std per experiment, duration mean ± std in s.
PAPER_ROWS = (
    ("paper manual", 227, 150, 77, 150, (9.1, 2.9), (6.0, 0.0), (3.1, 2.9), (299, 81)),
    ("paper semi-autonomous", 199, 143, 56, 150, (8.0, 2.5), (5.7, 0.5), (2.2, 2.6), (328, 92)),
    ("paper autonomous", 236, 135, 101, 150, (9.4, 2.9), (5.4, 0.8), (4.0, 3.1), (322, 75)),
)

_HEADER = (
    f"{'selection':<26} {'execs':>5} {'succ':>5} {'succ%':>5} {'fail':>5} {'fail%':>5} "
    f"{'cleared':>9} {'clr%':>4} | {'execs/ep':>10} {'succ/ep':>10} {'fail/ep':>10} "
    f"{'sim duration':>12} | {'wall/ep med':>11} {'max':>6}"
)


def _pm(ms: tuple[float, float]) -> str:
    return f"{ms[0]:.1f} ± {ms[1]:.1f}"


def _pct(n: float, d: float) -> str:
    return f"{100 * n / d:.0f}%" if d else "-"


def _row(
    label: str,
    counts: tuple[int, int, int, int, int],
    per_episode: tuple[tuple[float, float], ...],
    duration_s: tuple[float, float],
    wall_s: tuple[float, float] | None,
) -> str:
    execs, succ, fail, cleared, total = counts
    wall = f"{wall_s[0]:>9.1f} s {wall_s[1]:>4.0f} s" if wall_s else f"{'-':>11} {'-':>6}"
    e, s, f = (_pm(ms) for ms in per_episode)
    return (
        f"{label:<26} {execs:>5} {succ:>5} {_pct(succ, execs):>5} {fail:>5} "
        f"{_pct(fail, execs):>5} {f'{cleared}/{total}':>9} {_pct(cleared, total):>4} | "
        f"{e:>10} {s:>10} {f:>10} {mmss(duration_s[0]) + ' ± ' + mmss(duration_s[1]):>12} | {wall}"
    )


def _checks(summaries: dict[tuple[str, str], Summary], policy: str) -> list[str]:
    mine = [s for s in summaries.values() if s.policy == policy]
    execs = sum(s.grasp_executions for s in mine)
    succ = sum(s.successful_grasps for s in mine)
    episodes = sum(s.episodes for s in mine)
    gave_up = sum(s.gave_up for s in mine)
    wall = max(s.wall_time_max_s for s in mine)
    checks = [
        (
            f"objects cleared, {s.object_set} set >= {TARGET_CLEARED[s.object_set]:.0%}",
            s.cleared_rate >= TARGET_CLEARED[s.object_set],
            f"{s.cleared_rate:.1%} ({s.objects_cleared}/{s.objects_total})",
        )
        for s in mine
        if s.object_set in TARGET_CLEARED
    ]
    checks += [
        (
            f"successful executions >= {TARGET_SUCCESS:.0%}",
            execs > 0 and succ / execs >= TARGET_SUCCESS,
            f"{succ / execs:.1%} ({succ}/{execs})" if execs else "no executions",
        ),
        (
            f"gave up with objects left < {TARGET_GAVE_UP:.0%}",
            gave_up / episodes < TARGET_GAVE_UP,
            f"{gave_up} of {episodes} episodes",
        ),
        (
            f"wall time per episode < {TARGET_WALL_S:.0f} s",
            wall < TARGET_WALL_S,
            f"max {wall:.1f} s",
        ),
    ]
    return [f"  {'PASS' if ok else 'FAIL'}  {name:<40} {value}" for name, ok, value in checks]


def format_report(doc: dict[str, Any]) -> str:
    """The campaign in the shape of the paper's Fig. 4 (a table per object set), then reasons,
    what stopped the robot, errors and targets."""
    summaries = summarize(doc["episodes"])
    lines: list[str] = []
    for object_set in dict.fromkeys(k[0] for k in summaries):
        lines += [f"object set: {object_set}", _HEADER, "-" * len(_HEADER)]
        for s in (v for k, v in summaries.items() if k[0] == object_set):
            counts = (
                s.grasp_executions,
                s.successful_grasps,
                s.failed_grasps,
                s.objects_cleared,
                s.objects_total,
            )
            per_episode = (
                s.executions_per_episode,
                s.successes_per_episode,
                s.failures_per_episode,
            )
            wall = (s.wall_time_median_s, s.wall_time_max_s)
            label = POLICY_LABELS.get(s.policy, s.policy)
            lines.append(_row(label, counts, per_episode, s.sim_time_per_episode_s, wall))
        for label, execs, succ, fail, total, e, su, f, dur in PAPER_ROWS:
            lines.append(_row(label, (execs, succ, fail, succ, total), (e, su, f), dur, None))
        lines.append("")
    for s in summaries.values():
        name = f"{s.policy} ({s.object_set})"
        pad = " " * len(name)
        reasons = ", ".join(f"{k} {v}" for k, v in s.failure_reasons.most_common()) or "none"
        canceled = ", ".join(f"{k}: {v}" for k, v in s.canceled.most_common()) or "none"
        lines.append(f"{name}: {s.episodes} episodes; failure reasons: {reasons}")
        lines.append(f"{pad}  canceled episodes: {canceled}")
        if s.pulls:
            pulls = ", ".join(f"{k} {v}" for k, v in s.pulls.most_common())
            lines.append(f"{pad}  pulls away from a wall: {pulls}")
        if s.stopped_by:
            top = ", ".join(f"{k} {v}" for k, v in s.stopped_by.most_common(4))
            lines.append(f"{pad}  what stopped the robot (candidates left): {top}")
        if s.flat_left:
            kinds = ", ".join(f"{k} {v}" for k, v in s.flat_left.most_common())
            lines.append(
                f"{pad}  left as flat parts beyond the hand (the referee's kinds): {kinds}"
            )
    errors = doc.get("errors", [])
    lines.append(f"episodes that raised: {len(errors)}")
    for err in errors:
        where = err["traceback"][-3:] if err.get("traceback") else []
        lines.append(f"  {err['policy']} {err.get('object_set', 'full')} seed {err['seed']}: "
                     f"{err['error']}")  # fmt: skip
        lines += [f"    {ln.strip()}" for ln in where[:-1]]
    best = best_policy(summaries)
    if best is not None:
        lines += ["", f"issue 13 targets, best policy {best!r}:", *_checks(summaries, best)]
    if not doc["campaign"].get("complete", True):
        lines.append("(campaign incomplete: the table covers the episodes finished so far)")
    return "\n".join(lines)


def make_tasks(
    seeds: int,
    policies: Sequence[str],
    n_objects: int,
    objects: Sequence[str],
    *,
    first_seed: int = 0,
    object_sets: Sequence[str] = ("full",),
    mobile: bool = False,
    stances: bool = True,
    modes: Sequence[str] = ("autonomous",),
) -> list[Task]:
    """Seeds ``first_seed`` .. ``first_seed + seeds - 1`` in seed-major order, so the modes,
    policies and object sets progress together and a stopped campaign is paired. The autonomous
    mode runs every policy; the manual and semi-autonomous modes run once each, with the
    scripted operator (the first policy is recorded, and used only if it switches)."""
    objs = tuple(str(Path(o).resolve()) for o in objects)
    rows = [(m, p) for m in modes for p in (policies if m == "autonomous" else policies[:1])]
    return [
        Task(p, s, n_objects, objs, object_set=o, mobile=mobile, stances=stances, mode=m)
        for s in range(first_seed, first_seed + seeds)
        for o in object_sets
        for m, p in rows
    ]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--seeds", type=int, default=25, help="episodes per policy: N seeds from --first-seed"
    )
    ap.add_argument(
        "--first-seed",
        type=int,
        default=0,
        help="first seed (default 0; 25 with --seeds 25 checks a change tuned on 0..24 on "
        "held-out seeds)",
    )
    ap.add_argument("--policies", nargs="+", default=["clearance", "thorough", "highest"])
    ap.add_argument(
        "--modes",
        default="autonomous",
        help="comma-separated operational modes, e.g. manual,semi-autonomous,autonomous: "
        "manual and semi-autonomous run with the scripted operator (default autonomous)",
    )
    ap.add_argument(
        "--object-sets",
        nargs="+",
        choices=("full", "paper"),
        default=["full", "paper"],
        help="generated object sets, each on every seed (default both)",
    )
    ap.add_argument("--n-objects", type=int, default=6, help="objects per episode (paper: 6)")
    ap.add_argument(
        "--mobile",
        action="store_true",
        help="the platform drives and other stances are tried when none is left (beyond the "
        "paper; the cell's physics differ from a fixed platform's)",
    )
    ap.add_argument(
        "--start-stance-only",
        action="store_true",
        help="with --mobile: never leave the start stance (the baseline for --mobile)",
    )
    ap.add_argument("--objects", nargs="*", default=[], help="user object files (OBJ/STL/URDF)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", type=Path, default=Path("bench-results/episodes.json"))
    ap.add_argument("--report", type=Path, help="print the table of an existing results file")
    args = ap.parse_args(argv)
    if args.report is not None:
        print(format_report(json.loads(args.report.read_text())))
        return 0
    from affordgrasp.selection import policy_names  # no mujoco here: cheap in the parent

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    known_modes = ("manual", "semi-autonomous", "autonomous")
    if not modes or any(m not in known_modes for m in modes):
        ap.error(f"--modes takes a comma-separated list of {', '.join(known_modes)}")
    unknown = [p for p in args.policies if p not in policy_names()]
    missing = [o for o in args.objects if not Path(o).is_file()]
    bad_counts = args.seeds < 1 or args.n_objects < 1 or args.workers < 1 or args.first_seed < 0
    if unknown or missing or bad_counts:
        ap.error(
            f"unknown policies {unknown} (choose from {policy_names()}); missing object files "
            f"{missing}; --seeds, --n-objects and --workers must be >= 1, --first-seed >= 0"
        )
    tasks = make_tasks(
        args.seeds,
        args.policies,
        args.n_objects,
        args.objects,
        first_seed=args.first_seed,
        object_sets=args.object_sets,
        mobile=args.mobile,
        stances=not args.start_stance_only,
        modes=modes,
    )
    meta = {
        "modes": modes,
        "seeds": list(range(args.first_seed, args.first_seed + args.seeds)),
        "policies": list(args.policies),
        "object_sets": list(args.object_sets),
        "mobile": args.mobile,
        "stances": args.mobile and not args.start_stance_only,
        "n_objects": args.n_objects,
        "objects": list(tasks[0].objects),
        "workers": args.workers,
    }
    print(
        f"{len(tasks)} episodes ({args.seeds} seeds x {', '.join(modes)} "
        f"({', '.join(args.policies)}) x "
        f"{', '.join(args.object_sets)} set), "
        f"{args.workers} workers -> {args.out}",
        flush=True,
    )
    t0 = time.perf_counter()
    doc = run_campaign(tasks, workers=args.workers, out=args.out, meta=meta)
    print(f"\ncampaign wall time {mmss(time.perf_counter() - t0)}; results in {args.out}\n")
    print(format_report(doc), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
