"""Where in a box ARMAR-6 can take a top-down grasp near the floor: a reach map per box.

A grid of grasps over the box floor (grasp centre ``--height`` above it, closing along the
box's x or its y), each labelled as the episode labels it (``plan_grasp``: both arms, flips
and tilts, the hand's way down, IK for grasp, pre-pose and lift, self and box collisions).

Two grids of the cell's box are measured in one run:

- the target grid (issue 13): 6 x 8 points reaching to ``--wall`` (4 cm) from each wall, where
  the objects of a pile come to rest; a point counts when either closing direction is feasible,
  and the target is at least 95% of points;
- the inner grid the project measured first: 5 x 7 points stopping about 8 cm short of the walls.

Each is printed as a map per closing direction, with its feasible fractions and the most common
reasons for refusal (the first hit of the arm tried last), then the dev scenes' smaller box. A
feasible grasp whose open hand passes within ``ROOM`` (2 mm) of a box on its way down is marked
``~``: in the cell, the hand and a wall push from 1.5 mm (their contact margins added), so such
a grasp meets the wall; each map says how many of its points keep that room. The labels shift
such a grasp a few millimetres away from the wall when that gives it room (``with_room``), so a
``~`` is a grasp no shift up to ``MAX_SHIFT`` frees.

With ``--bound``, the hand's own bound on the target grid is measured too (``hand_bound``):
for each point, whether any orientation of the open hand (turns about the vertical, the palm's
width axis and the closing axis, every ``--bound-step`` degrees over all of them) puts its
palm, flange and last wrist link clear of the box, the fingers and thumb allowed to touch
anything and no IK asked. A point without one is out of reach of this hand's power grasp
whatever the arm, the stance or the contact rules.

    python bench/bench_reach.py [--height M] [--wall M] [--nx N] [--ny N] [--bound]
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

import affordgrasp  # noqa: F401  (chooses headless OpenGL before MuJoCo is imported)
from affordgrasp.execution import ArmKinematics
from affordgrasp.execution._feasibility import plan_grasp, sweep_top
from affordgrasp.execution._variants import DEFAULT_YAWS_DEG
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.sim.cell import DEFAULT_SOURCE_BOX, DEFAULT_TARGET_BOX

DEV_SCENES_BOX = BoxSpec(center=(0.62, 0.0, 0.91), size=(0.40, 0.56, 0.22))
TARGET_POINTS = 0.95
ROOM = 0.002  # m: the hand's way down nearer a box than this is marked tight ("~")
YAWS = (0, 90)


@dataclass(frozen=True)
class Grid:
    """Grid points over a box floor: ``nx`` x ``ny``, offsets from the centre in the box frame."""

    label: str
    xs: tuple[float, ...]
    ys: tuple[float, ...]

    @classmethod
    def to_walls(cls, label: str, box: BoxSpec, wall: float, nx: int, ny: int) -> Grid:
        """Reaching to ``wall`` m from each wall."""
        hx, hy = box.size[0] / 2 - wall, box.size[1] / 2 - wall
        return cls(label, tuple(np.linspace(-hx, hx, nx)), tuple(np.linspace(-hy, hy, ny)))

    @classmethod
    def inner(cls, label: str, box: BoxSpec, nx: int = 5, ny: int = 7) -> Grid:
        """The first grid: 70% of the box's x and 80% of its y."""
        return cls(
            label,
            tuple(np.linspace(-0.35, 0.35, nx) * box.size[0]),
            tuple(np.linspace(-0.40, 0.40, ny) * box.size[1]),
        )


@dataclass
class ReachMap:
    grid: Grid
    # (i, j, yaw) -> "r-15*~": arm, tilt, turned about the vertical, tight (within ROOM)
    cells: dict[tuple[int, int, int], str | None]
    reasons: Counter[str]
    seconds: float

    def grasps(self) -> tuple[int, int]:
        return sum(v is not None for v in self.cells.values()), len(self.cells)

    def points(self, *, roomy: bool = False) -> tuple[int, int]:
        """Points feasible for at least one closing direction (with ``roomy``, by a grasp
        whose hand keeps ``ROOM`` from the boxes), and all points."""
        nx, ny = len(self.grid.xs), len(self.grid.ys)

        def ok(c: str | None) -> bool:
            return c is not None and not (roomy and c.endswith("~"))

        n = sum(any(ok(self.cells[(i, j, y)]) for y in YAWS) for i in range(nx) for j in range(ny))
        return n, nx * ny


def _short(reason: str | None) -> str:
    """The part of a refusal that names what hit what, without distances and heights."""
    text = (reason or "?").split(" (")[0].split(", ")[0].split(": best")[0]
    return text.replace("right_", "").replace("left_", "")


def reach_map(box: BoxSpec, grid: Grid, height: float, *, turns: bool = True) -> ReachMap:
    """Label every grid point and closing direction with ``plan_grasp`` for both arms;
    without ``turns``, no variant turned about the vertical (the labels before session 11)."""
    t0 = time.perf_counter()
    kin = ArmKinematics({"source": box, "target": DEFAULT_TARGET_BOX})
    cells: dict[tuple[int, int, int], str | None] = {}
    reasons: Counter[str] = Counter()
    for (i, dx), (j, dy), yaw in itertools.product(enumerate(grid.xs), enumerate(grid.ys), YAWS):
        p = np.array(box.center) + box.R_robot_box() @ np.array([dx, dy, 0.0])
        p[2] = box.floor_z + height
        a = np.deg2rad(yaw) + box.yaw
        x = np.array([np.cos(a), np.sin(a), 0.0])
        z = np.array([0.0, 0.0, -1.0])
        T = SE3.from_rotation_and_translation(np.column_stack([x, np.cross(z, x), z]), p)
        cells[(i, j, yaw)] = None
        why = None
        for arm in ("right", "left"):
            plan = plan_grasp(
                kin, T, arm, q_current=kin.home(arm), yaws_deg=DEFAULT_YAWS_DEG if turns else ()
            )
            if plan.feasible:
                turned = "*" if plan.yaw_deg else ""
                top_z = sweep_top(kin, plan.T_robot_tcp_prepose)
                tight = kin.hand_sweep_collisions(
                    arm, plan.T_robot_tcp_grasp, top_z=top_z, clearance=ROOM
                )
                cells[(i, j, yaw)] = f"{arm[0]}{plan.tilt_deg:+3.0f}{turned}{'~' if tight else ''}"
                break
            why = plan.reason
        if cells[(i, j, yaw)] is None:
            reasons[_short(why)] += 1
    return ReachMap(grid, cells, reasons, time.perf_counter() - t0)


# The hand's parts that must stay clear of the box in ``hand_bound``: the fingers and thumb,
# which bend and slide, may touch; these are rigid and carry the wrist.
RIGID_PARTS = ("palm", "flange", "wri")


def _rotation(axis: int, deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    i, j = [k for k in range(3) if k != axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def hand_bound(
    box: BoxSpec, grid: Grid, height: float, step_deg: float
) -> dict[tuple[int, int], bool]:
    """(i, j) -> whether some orientation of either open hand with its TCP at the grid point,
    ``height`` over the floor, keeps the palm, flange and last wrist link clear of the boxes
    (``RIGID_PARTS``; fingers may touch): turns about the vertical over 360°, about the palm's
    width axis over ±90° and about the closing axis over 360°, every ``step_deg``."""
    kin = ArmKinematics({"source": box, "target": DEFAULT_TARGET_BOX})
    R_down = np.diag([1.0, -1.0, -1.0])  # top-down, closing along x
    turns = [
        _rotation(2, a + np.degrees(box.yaw)) @ R_down @ _rotation(1, t) @ _rotation(0, r)
        for a in np.arange(0.0, 360.0, step_deg)
        for t in np.arange(-90.0, 90.0 + 1e-9, step_deg)
        for r in np.arange(-180.0, 180.0, step_deg)
    ]
    out: dict[tuple[int, int], bool] = {}
    for (i, dx), (j, dy) in itertools.product(enumerate(grid.xs), enumerate(grid.ys)):
        p = np.array(box.center) + box.R_robot_box() @ np.array([dx, dy, 0.0])
        p[2] = box.floor_z + height
        out[(i, j)] = any(
            not any(
                part in c.geom1
                for c in kin.hand_collisions(arm, SE3.from_rotation_and_translation(R, p))
                for part in RIGID_PARTS
            )
            for R in turns
            for arm in ("right", "left")
        )
    return out


def _print_map(m: ReachMap) -> None:
    ok, n = m.grasps()
    pts, npts = m.points()
    roomy, _ = m.points(roomy=True)
    print(f"  {m.grid.label}: {pts}/{npts} points feasible for at least one closing direction "
          f"({pts / npts:.0%}), {roomy} of them with {ROOM * 1000:.0f} mm of room; "
          f"{ok}/{n} grasps ({ok / n:.0%}); {m.seconds:.0f} s")  # fmt: skip
    for yaw in YAWS:
        print(f"    closing along the box's {'x' if yaw == 0 else 'y'} (far side at the top; "
              "r/l = arm, the tilt in °, * turned about the vertical, ~ within "
              f"{ROOM * 1000:.0f} mm of a box; . = no arm)")  # fmt: skip
        for i in reversed(range(len(m.grid.xs))):
            row = (m.cells[(i, j, yaw)] or "  . " for j in range(len(m.grid.ys)))
            print("      " + " ".join(f"{c:>7}" for c in row))
    if m.reasons:
        top = ", ".join(f"{r} {c}" for r, c in m.reasons.most_common(4))
        print(f"    refusals, most common first: {top}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--height", type=float, default=0.03, help="grasp above the floor, m")
    ap.add_argument("--wall", type=float, default=0.04, help="target grid's distance to walls, m")
    ap.add_argument("--nx", type=int, default=6, help="target grid rows along the box's x")
    ap.add_argument("--ny", type=int, default=8, help="target grid columns along the box's y")
    ap.add_argument(
        "--bound", action="store_true", help="measure the hand's bound on the target grid too"
    )
    ap.add_argument("--bound-step", type=float, default=15.0, help="its angle step, degrees")
    args = ap.parse_args(argv)
    box = DEFAULT_SOURCE_BOX
    s = ", ".join(f"{v:.2f}" for v in box.size)
    print(f"cell (Euro 800x600), inner {s} m, grasps {args.height * 100:.0f} cm over the floor")
    label = f"target grid, {args.wall * 100:.0f} cm from each wall, {args.nx} x {args.ny}"
    target = reach_map(box, Grid.to_walls(label, box, args.wall, args.nx, args.ny), args.height)
    _print_map(target)
    unturned = Grid.to_walls(
        f"{label}, no turns about the vertical", box, args.wall, args.nx, args.ny
    )
    square = reach_map(box, unturned, args.height, turns=False)
    _print_map(square)
    _print_map(
        reach_map(box, Grid.inner("inner grid, about 8 cm short of the walls", box), args.height)
    )
    dev = reach_map(
        DEV_SCENES_BOX, Grid.inner("dev scenes' box (0.40 x 0.56 m)", DEV_SCENES_BOX), args.height
    )
    _print_map(dev)
    pts, npts = target.points()
    verdict = "PASS" if pts / npts >= TARGET_POINTS else "FAIL"
    before, _ = square.points()
    roomy, _ = target.points(roomy=True)
    print(f"\ntarget: {verdict}  points feasible on the target grid >= {TARGET_POINTS:.0%}: "
          f"{pts / npts:.0%} ({pts}/{npts}); with {ROOM * 1000:.0f} mm of room "
          f"{roomy / npts:.0%} ({roomy}/{npts}); without turns about the vertical "
          f"{before / npts:.0%} ({before}/{npts})")  # fmt: skip
    if args.bound:
        t0 = time.perf_counter()
        grid = Grid.to_walls(label, box, args.wall, args.nx, args.ny)
        bound = hand_bound(box, grid, args.height, args.bound_step)
        n = sum(bound.values())
        print(f"\nthe hand's bound on the target grid: {n}/{npts} points ({n / npts:.0%}) have "
              "an orientation with the palm, flange and last wrist link clear of the box "
              f"(fingers may touch, no IK; every {args.bound_step:.0f}°, "
              f"{time.perf_counter() - t0:.0f} s); no orientation at all (x):")  # fmt: skip
        for i in reversed(range(args.nx)):
            print(
                "      " + " ".join(f"{'o' if bound[(i, j)] else 'x':>3}" for j in range(args.ny))
            )
        if n / npts < TARGET_POINTS:
            print(f"  the target ({TARGET_POINTS:.0%}) is above this hand's bound")
    return 0


if __name__ == "__main__":
    sys.exit(main())
