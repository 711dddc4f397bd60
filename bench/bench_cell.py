"""The simulated work cell against its targets, measured in one run on this machine.

- build and settle a 6-object scene with ARMAR-6: target < 10 s (one core);
- physics speed with the robot and 6 objects in contact: target >= 20x real time (best of
  three runs of 5 s simulated per workload). Three
  workloads per scene: the pile at rest with every body awake (each contact solved every
  step), the cell's default (island sleeping after settling) with the pile at rest, and the
  default while the right arm sweeps to and fro above the box;
- `scene` + `extract` coverage over many seeds, generated and user objects: target >= 95%.

    python bench/bench_cell.py [--seeds N] [--coverage-seeds N]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco

from affordgrasp.affordances import GraspAffordance
from affordgrasp.cli import main as cli
from affordgrasp.experiments import Coverage, score_affordances
from affordgrasp.sim.cell import ROBOT_PREFIX, Cell, CellConfig, build_scene
from affordgrasp.sim.objects import generate_objects
from affordgrasp.sim.robot import ArmarLayout

WORKLOADS = ("awake", "sleeping", "arm moving")


def _speed(cell: Cell, seconds: float, *, sweep: bool = False, repeats: int = 3) -> float:
    """Simulated seconds per wall-clock second over ``seconds`` of robot time: the best of
    ``repeats`` runs, as ``timeit`` reports (the machines are shared; a slower run measures
    the neighbours, not the physics)."""
    m, d = cell.model, cell.data
    layout = ArmarLayout(prefix=ROBOT_PREFIX)
    act = [m.actuator(a).id for a in layout.arm_actuators("right")]
    home = d.ctrl[act].copy()
    dt = m.opt.timestep
    n = round(seconds / dt)
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(0, n, 10):
            if sweep:  # shoulder and elbow swing 0.3 rad at 0.5 Hz: the arm passes over the box
                phase = np.sin(2 * np.pi * 0.5 * k * dt)
                d.ctrl[act[0]] = home[0] + 0.3 * phase
                d.ctrl[act[3]] = home[3] + 0.3 * phase
            cell.step(10)
        best = max(best, n * dt / (time.perf_counter() - t0))
    return best


def build_and_speed(seed: int) -> tuple[float, dict[str, float]]:
    """Build-and-settle time, s, and the physics speed of each workload, x real time."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    objects = generate_objects(rng, 6)
    cell, _ = build_scene(objects, seed=rng, config=CellConfig(robot=True, sleep=False))
    build_s = time.perf_counter() - t0
    speeds = {"awake": _speed(cell, 5.0)}
    cell.model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP  # the default: CellConfig.sleep
    speeds["sleeping"] = _speed(cell, 5.0)
    speeds["arm moving"] = _speed(cell, 5.0, sweep=True)
    return build_s, speeds


def user_meshes(folder: Path) -> list[str]:
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    trimesh.creation.annulus(r_min=0.02, r_max=0.03, height=0.22).export(folder / "tube.obj")
    bracket = trimesh.util.concatenate(
        [
            trimesh.creation.box([0.16, 0.04, 0.008]),
            trimesh.creation.box([0.008, 0.04, 0.08]).apply_translation([0.076, 0, 0.04]),
        ]
    )
    bracket.export(folder / "bracket.stl")
    trimesh.creation.cylinder(radius=0.025, height=0.18).export(folder / "rod.stl")
    canal = trimesh.util.concatenate(
        [
            trimesh.creation.box([0.25, 0.06, 0.006]),
            trimesh.creation.box([0.25, 0.006, 0.04]).apply_translation([0, 0.027, 0.02]),
            trimesh.creation.box([0.25, 0.006, 0.04]).apply_translation([0, -0.027, 0.02]),
        ]
    )
    canal.export(folder / "canal.obj")
    (folder / "widget.urdf").write_text(
        '<robot name="widget"><link name="base"><collision><geometry>'
        '<mesh filename="tube.obj" scale="1.2 1.2 1"/></geometry></collision></link></robot>'
    )
    return [
        str(folder / n) for n in ("tube.obj", "bracket.stl", "rod.stl", "canal.obj", "widget.urdf")
    ]


def scene_extract(tmp: Path, seed: int, objects: list[str] | None) -> Coverage:
    d = tmp / f"scene_{seed}"
    args = ["scene", "--seed", str(seed), "--out", str(d)] + (
        ["--objects", *objects] if objects else []
    )
    if cli(args) != 0:
        raise SystemExit(f"scene failed for seed {seed}")
    out = tmp / f"aff_{seed}.json"
    frames = [str(p) for p in sorted(d.glob("frame_*.ply"))]
    if (
        cli(["extract", *frames, "--scene", str(d / "scene.json"), "--out", str(out), "--quiet"])
        != 0
    ):
        raise SystemExit(f"extract failed for seed {seed}")
    import json

    affs = [GraspAffordance.from_dict(a) for a in json.loads(out.read_text())["affordances"]]
    return score_affordances(d, affs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5, help="scenes timed (default 5)")
    ap.add_argument(
        "--coverage-seeds", type=int, default=10, help="scenes scored per kind (default 10)"
    )
    args = ap.parse_args(argv)
    builds: list[float] = []
    speeds: dict[str, list[float]] = {w: [] for w in WORKLOADS}
    for s in range(args.seeds):
        b, x = build_and_speed(s)
        builds.append(b)
        for w in WORKLOADS:
            speeds[w].append(x[w])
        each = ", ".join(f"{w} {x[w]:5.1f}x" for w in WORKLOADS)
        print(f"seed {s}: build+settle {b:5.2f} s; physics (x real time) {each}", flush=True)
    print(
        f"build+settle: median {np.median(builds):.2f} s, max {max(builds):.2f} s (target < 10 s)"
    )
    for w in WORKLOADS:
        print(
            f"physics, {w}: median {np.median(speeds[w]):.1f}x, min {min(speeds[w]):.1f}x "
            "real time (target >= 20x)"
        )
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        meshes = user_meshes(tmp / "meshes")
        for label, objs in (("generated", None), ("user meshes", meshes)):
            if args.coverage_seeds <= 0:
                break
            total = Coverage(0, 0, 0, 0)
            for s in range(100, 100 + args.coverage_seeds):
                total = total + scene_extract(tmp / label.replace(" ", "_"), s, objs)
                print(f"  {label} seed {s}: {total}", flush=True)
            print(f"{label}: {total} (target coverage >= 95%)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
