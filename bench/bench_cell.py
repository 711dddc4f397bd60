"""The simulated work cell against its targets, measured in one run on this machine.

- build and settle a 6-object scene with ARMAR-6: target < 10 s (one core);
- physics speed with the robot and 6 objects in contact: target >= 20x real time;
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

from affordgrasp.affordances import GraspAffordance
from affordgrasp.cli import main as cli
from affordgrasp.experiments import Coverage, score_affordances
from affordgrasp.sim.cell import CellConfig, build_scene
from affordgrasp.sim.objects import generate_objects


def build_and_speed(seed: int) -> tuple[float, float]:
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    objects = generate_objects(rng, 6)
    cell, _ = build_scene(objects, seed=rng, config=CellConfig(robot=True))
    build_s = time.perf_counter() - t0
    n = 2500  # 5 s of simulated time with the settled pile in contact
    t0 = time.perf_counter()
    cell.step(n)
    wall = time.perf_counter() - t0
    return build_s, n * cell.model.opt.timestep / wall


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
    builds, speeds = [], []
    for s in range(args.seeds):
        b, x = build_and_speed(s)
        builds.append(b)
        speeds.append(x)
        print(f"seed {s}: build+settle {b:5.2f} s, physics {x:5.1f}x real time", flush=True)
    print(
        f"build+settle: median {np.median(builds):.2f} s, max {max(builds):.2f} s (target < 10 s)"
    )
    print(
        f"physics: median {np.median(speeds):.1f}x, min {min(speeds):.1f}x real time "
        "(target >= 20x)"
    )
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        meshes = user_meshes(tmp / "meshes")
        for label, objs in (("generated", None), ("user meshes", meshes)):
            total = Coverage(0, 0, 0, 0)
            for s in range(100, 100 + args.coverage_seeds):
                total = total + scene_extract(tmp / label.replace(" ", "_"), s, objs)
                print(f"  {label} seed {s}: {total}", flush=True)
            print(f"{label}: {total} (target coverage >= 95%)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
