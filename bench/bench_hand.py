"""What ARMAR-6's hand holds lying on a floor, and how many of a campaign's objects that leaves.

Part 1, the hand alone: the floating hand (``floating_hand_spec``: the hand on a stiff 6-DoF
base, no arm) comes straight down over an object lying on a floor to a TCP height, turned
about the palm's width axis by a tilt and shifted across the object by an offset, closes,
lifts 20 cm and waits 1 s. The object counts as held when it is still 10 cm up. The objects
are the generator's flat cases: plates of each thickness lying flat, a bracket lying with one
leg standing (its flat leg on the fingers' side or on the thumb's), a cable canal lying open
side up, and a thin pipe. The grid is every height x tilt x offset; the table gives, per
object and tilt, the trials held at the best height, and the object's total.

Part 1b, ``--rolls``: the same trials with the hand also rolled about its closing axis, thumb
side down (positive) or up (negative), as the feasibility labels roll it (``thumb_down_roll``),
at the first tilt (-15°), TCP 2, 3 and 4 cm up, for the right hand and the mirrored left.

Part 1c, ``--yaws``: the same trials with the hand turned about the vertical, as the labels
turn a grasp whose forearm meets a wall (``DEFAULT_YAWS_DEG``): the closing direction crosses
the object at that angle, at -15°, TCP 2, 3 and 4 cm up, the right hand.

Part 1d, ``--wide``: plates wider than the hand opens (20 cm across the closing direction),
10, 12 and 15 mm thick, lying flat, taken at an edge as the extractors offer it: the fingers
beyond the edge and the thumb on top, or the other way round, the edge -3 to +3 cm from the TCP
(5 positions), TCP 0-3 cm up (4 heights), every tilt of part 1: 100 trials per plate and side.

Part 2, ``--census N``: the settled scenes of seeds 0..N-1, built as ``run_episode`` builds
them. Simulator ground truth, used here only to count: plates lying flat (their box's height
under ``--flat`` thickness) that are thinner than the thinnest plate the hand held in part 1,
and plates lying flat whose narrower side is wider than the hand closes around
(``WHOLE_WIDTH``), which part 1d finds beyond the hand however thick.
No one-hand grasp lifts those: nothing gets under a rigid plate on a flat floor, and pushing
it against a wall does not tilt it (to tilt, its end at the wall would have to rise, and the
only push that could raise it, the wall's, acts no higher than the hand's pull on the plate's
top: together they press that end down). Only luck (another object pushed under it) or a
second hand lifts them.

    python bench/bench_hand.py [--rolls] [--yaws] [--wide] [--census 25]
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from collections.abc import Sequence

import mujoco
import numpy as np

import affordgrasp  # noqa: F401  (chooses headless OpenGL before MuJoCo is imported)
from affordgrasp.execution import grasp_variants
from affordgrasp.execution._variants import turn_about_x, turn_about_z
from affordgrasp.geometry import SE3
from affordgrasp.sim import robot
from affordgrasp.sim.objects import MATERIALS, ObjectSpec, Part, add_object

# Top-down TCP: approach along -z, closing along +x (thumb at -x, fingers at +x).
R_TOP_DOWN = np.diag([1.0, -1.0, -1.0])
HEIGHTS = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05)
TILTS_DEG = (-30.0, -15.0, 0.0, 15.0, 30.0)
OFFSETS = (-0.006, 0.0, 0.006)
PLATE_MM = (4, 6, 8, 10, 12, 15)


def _spec(name: str, parts: Sequence[Part], material: str) -> ObjectSpec:
    mat = MATERIALS[material]
    volume = sum(p.volume() for p in parts)
    return ObjectSpec(
        name=name,
        kind="probe",
        parts=tuple(parts),
        mass=mat.density * volume,
        friction=float(np.mean(mat.friction)),
        color=(*mat.colors[0], 1.0),
        source="probe",
        material=material,
    )


def _box(half: Sequence[float], pos: Sequence[float]) -> Part:
    return Part("box", tuple(half), tuple(pos))  # type: ignore[arg-type]


def plate(thickness: float) -> ObjectSpec:
    """A steel plate 6 cm across the closing direction, 12 cm along the palm, lying flat."""
    t = thickness
    return _spec(f"plate_{t * 1000:.0f}mm", [_box((0.03, 0.06, t / 2), (0, 0, t / 2))], "steel")


def bracket(leg: float, flat_leg_to_fingers: bool) -> ObjectSpec:
    """A 4 mm steel angle 16 cm long lying on one leg (3 cm), the other ``leg`` m standing at
    x = 0; the flat leg reaches towards the fingers (+x) or the thumb (-x)."""
    s = 1.0 if flat_leg_to_fingers else -1.0
    t = 0.004
    side = "fingers" if flat_leg_to_fingers else "thumb"
    return _spec(
        f"bracket_{leg * 100:.1f}cm_flat_to_{side}",
        [
            _box((0.015, 0.08, t / 2), (s * 0.015, 0, t / 2)),
            _box((t / 2, 0.08, leg / 2), (s * t / 2, 0, leg / 2)),
        ],
        "steel",
    )


def canal(height: float) -> ObjectSpec:
    """A PVC U profile 6 cm wide and ``height`` m high, 20 cm long, open side up."""
    t = 0.004
    parts = [_box((0.03, 0.1, t / 2), (0, 0, t / 2))]
    parts += [
        _box((t / 2, 0.1, height / 2), (sx * (0.03 - t / 2), 0, height / 2)) for sx in (-1, 1)
    ]
    return _spec(f"canal_{height * 100:.1f}cm", parts, "pvc")


def pipe(diameter: float) -> ObjectSpec:
    """A PVC rod of ``diameter`` m, 20 cm long, lying along the palm (y)."""
    r = diameter / 2
    q = (np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0)
    return _spec(
        f"pipe_{diameter * 100:.0f}cm", [Part("cylinder", (r, 0.1, 0.0), (0, 0, r), q)], "pvc"
    )


def wide_plate(thickness: float, edge: float, fingers_out: bool) -> ObjectSpec:
    """A steel plate 20 cm across the closing direction and 12 cm along the palm, lying flat,
    its edge at x = ``edge``: the plate reaches towards the thumb (-x, the fingers beyond the
    edge) when ``fingers_out``, else towards the fingers (+x, the thumb beyond it)."""
    s = -1.0 if fingers_out else 1.0
    t = thickness
    side = "fingers" if fingers_out else "thumb"
    return _spec(
        f"wide_plate_{t * 1000:.0f}mm_{side}_out_{edge * 1000:+.0f}",
        [_box((0.10, 0.06, t / 2), (edge + s * 0.10, 0, t / 2))],
        "steel",
    )


WIDE_MM = (10, 12, 15)
EDGES = (-0.03, -0.015, 0.0, 0.015, 0.03)


def wide_table() -> dict[tuple[int, bool], int]:
    """(thickness mm, fingers beyond the edge) -> trials held of 100 (``EDGES`` x TCP 0-3 cm
    up x ``TILTS_DEG``)."""
    out = {}
    for mm, fingers_out in itertools.product(WIDE_MM, (True, False)):
        out[(mm, fingers_out)] = sum(
            holds(wide_plate(mm / 1000, edge, fingers_out), h, tilt, 0.0)
            for edge in EDGES
            for h in (0.0, 0.01, 0.02, 0.03)
            for tilt in TILTS_DEG
        )
        print(".", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return out


def probe_objects() -> list[ObjectSpec]:
    out = [plate(mm / 1000) for mm in PLATE_MM]
    out += [bracket(leg, f) for leg in (0.023, 0.031) for f in (True, False)]
    out += [canal(0.023), pipe(0.03)]
    return out


def holds(
    obj: ObjectSpec,
    height: float,
    tilt_deg: float,
    offset: float,
    side: str = "right",
    roll_deg: float = 0.0,
    yaw_deg: float = 0.0,
) -> bool:
    """One trial (see the module doc): True when the object is still 10 cm up at the end.
    ``roll_deg`` rolls the hand about its closing axis, thumb side down when positive;
    ``yaw_deg`` turns it about the vertical."""
    spec = robot.floating_hand_spec(side=side)
    add_object(spec, obj)
    model = spec.compile()
    data = mujoco.MjData(model)
    hand = [model.actuator(a).id for a in robot.LAYOUT.hand_actuators(side)]
    # The tilt as the feasibility labels turn a grasp: about the TCP's y (palm width).
    top_down = SE3.from_rotation_and_translation(R_TOP_DOWN, np.zeros(3))
    R = grasp_variants(top_down, (tilt_deg,))[0][0].rotation()
    if roll_deg:
        R = R @ turn_about_x(_thumb_down_sign(side) * roll_deg)
    if yaw_deg:
        R = turn_about_z(yaw_deg) @ R

    def tcp(z: float) -> np.ndarray:
        return robot.floating_hand_ctrl(SE3.from_rotation_and_translation(R, [offset, 0.0, z]))

    data.qpos[:6] = data.ctrl[:6] = tcp(height + 0.2)
    mujoco.mj_forward(model, data)

    def run(seconds: float, z: tuple[float, float] | None = None, close: bool = False) -> None:
        n = round(seconds / model.opt.timestep)
        for k in range(1, n + 1):
            s = k / n
            if z is not None:
                data.ctrl[:6] = tcp(z[0] + (z[1] - z[0]) * s)
            if close:
                data.ctrl[hand] = s
            mujoco.mj_step(model, data)

    run(0.3)
    run(1.0, (height + 0.2, height))
    run(0.8, close=True)
    run(0.2)
    run(1.0, (height, height + 0.2))
    run(1.0)
    body = model.body(f"obj/{obj.name}").id
    return bool(data.xipos[body, 2] > 0.10)


def _thumb_down_sign(side: str) -> float:
    """+1 or -1: the sign of the turn about the TCP's x that lowers this hand's thumb, from
    the robot's self-model (``thumb_down_roll``, the labels' own rule)."""
    from affordgrasp.execution import ArmKinematics
    from affordgrasp.execution._variants import thumb_down_roll

    if side not in _SIGNS:
        _SIGNS[side] = thumb_down_roll(ArmKinematics({}), side, 1.0)  # type: ignore[arg-type]
    return _SIGNS[side]


_SIGNS: dict[str, float] = {}
ROLLS_DEG = (0.0, 25.0, 35.0, 45.0, 55.0, -30.0, -50.0)
ROLL_OBJECTS = ("pipe_3cm", "canal_2.3cm", "bracket_3.1cm_flat_to_fingers", "plate_15mm")


def roll_table(
    objects: Sequence[ObjectSpec], rolls_deg: Sequence[float] = ROLLS_DEG, side: str = "right"
) -> dict[str, dict[float, int]]:
    """object name -> roll -> trials held of 9 (TCP 2, 3, 4 cm up x ``OFFSETS``), at -15°."""
    out: dict[str, dict[float, int]] = {}
    for obj in objects:
        out[obj.name] = {
            roll: sum(
                holds(obj, h, -15.0, dx, side=side, roll_deg=roll)
                for h in (0.02, 0.03, 0.04)
                for dx in OFFSETS
            )
            for roll in rolls_deg
        }
        print(".", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return out


YAWS_DEG = (0.0, 15.0, 30.0, 40.0, -30.0, -40.0)
YAW_OBJECTS = ("pipe_3cm", "canal_2.3cm", "bracket_3.1cm_flat_to_fingers", "plate_15mm")


def yaw_table(
    objects: Sequence[ObjectSpec], yaws_deg: Sequence[float] = YAWS_DEG
) -> dict[str, dict[float, int]]:
    """object name -> yaw -> trials held of 9 (TCP 2, 3, 4 cm up x ``OFFSETS``), at -15°,
    the right hand."""
    out: dict[str, dict[float, int]] = {}
    for obj in objects:
        out[obj.name] = {
            yaw: sum(
                holds(obj, h, -15.0, dx, yaw_deg=yaw) for h in (0.02, 0.03, 0.04) for dx in OFFSETS
            )
            for yaw in yaws_deg
        }
        print(".", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return out


def hold_table(
    objects: Sequence[ObjectSpec],
    heights: Sequence[float] = HEIGHTS,
    tilts_deg: Sequence[float] = TILTS_DEG,
    offsets: Sequence[float] = OFFSETS,
) -> dict[str, dict[tuple[float, float], int]]:
    """object name -> (tilt, height) -> trials held (of ``len(offsets)``)."""
    out: dict[str, dict[tuple[float, float], int]] = {}
    for obj in objects:
        out[obj.name] = {
            (tilt, h): sum(holds(obj, h, tilt, dx) for dx in offsets)
            for tilt, h in itertools.product(tilts_deg, heights)
        }
        print(".", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return out


def thinnest_plate_held(table: dict[str, dict[tuple[float, float], int]]) -> float | None:
    """Thickness of the thinnest probe plate held in any trial, m."""
    held = [mm for mm in PLATE_MM if any(table.get(f"plate_{mm}mm", {}).values())]
    return min(held) / 1000 if held else None


# The widest whole object the hand closes around: the extractors' opening less clearance.
WHOLE_WIDTH = 0.11


def census(n_seeds: int, flat: float) -> tuple[int, list[tuple[int, str, float, str]]]:
    """Objects in the box over the settled scenes of seeds 0..n-1, and (seed, name, height of
    its bounding box, why) of the plates among them lying flat that are thinner than ``flat``
    ("thin") or whose narrower side is wider than ``WHOLE_WIDTH`` ("wide"). Simulator ground
    truth: for counting only."""
    from affordgrasp.experiments._episode import EpisodeConfig
    from affordgrasp.sim.cell import CellConfig, build_scene
    from affordgrasp.sim.objects import generate_objects

    cfg = EpisodeConfig()
    out = []
    in_box = 0
    for seed in range(n_seeds):
        rng = np.random.default_rng(seed)  # as run_episode draws it
        specs = generate_objects(rng, cfg.n_objects)
        sizes = {o.name: sorted(2 * v for v in o.parts[0].size) for o in specs}
        cell, _ = build_scene(specs, seed=rng, config=CellConfig(robot=True, sleep=cfg.sleep))
        for s in cell.object_states():
            in_box += s.in_box
            if not (s.in_box and s.source == "plate"):
                continue
            thick, narrow, _ = sizes[s.name]
            tall = float(s.aabb_max[2] - s.aabb_min[2])
            if tall < flat:
                out.append((seed, s.name, tall, "thin"))
            elif tall < thick + 0.005 and narrow > WHOLE_WIDTH:  # flat, however thick
                out.append((seed, s.name, tall, "wide"))
        print(".", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return in_box, out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--census", type=int, default=0, metavar="N", help="also count seeds 0..N-1")
    ap.add_argument("--rolls", action="store_true", help="also the rolled hand's table")
    ap.add_argument(
        "--yaws", action="store_true", help="also the table of turns about the vertical"
    )
    ap.add_argument(
        "--wide", action="store_true", help="also edge grasps on plates wider than the hand"
    )
    ap.add_argument(
        "--flat", type=float, default=None, help="census threshold, m (default: thinnest held)"
    )
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    objects = probe_objects()
    table = hold_table(objects)
    n = len(OFFSETS)
    head = " ".join(f"{t:>+6.0f}°" for t in TILTS_DEG)
    heights = ", ".join(f"{h * 100:.0f}" for h in HEIGHTS)
    print(f"held of {n} offsets at the best TCP height ({heights} cm)")
    print(f"{'object':32s} {head}   all trials")
    for obj in objects:
        row = table[obj.name]
        best = [max(row[(t, h)] for h in HEIGHTS) for t in TILTS_DEG]
        total = sum(row.values())
        print(
            f"{obj.name:32s} "
            + " ".join(f"{b:>5d}/{n}" for b in best)
            + f"   {total:3d}/{len(row) * n}"
        )
    thin = thinnest_plate_held(table)
    print(f"thinnest plate held lying flat: {'none' if thin is None else f'{thin * 1000:.0f} mm'}")
    if args.rolls:
        chosen = [o for o in objects if o.name in ROLL_OBJECTS]
        for side in ("right", "left"):
            rolls = roll_table(chosen, side=side)
            head = " ".join(f"{r:>+6.0f}°" for r in ROLLS_DEG)
            print(f"{side} hand rolled about the closing axis (+ thumb side down), -15°, "
                  f"held of 9 (TCP 2-4 cm x {n} offsets)")  # fmt: skip
            print(f"{'object':32s} {head}")
            for name, row in rolls.items():
                print(f"{name:32s} " + " ".join(f"{row[r]:>5d}/9" for r in ROLLS_DEG))
    if args.yaws:
        chosen = [o for o in objects if o.name in YAW_OBJECTS] + [pipe(0.05)]
        yaws = yaw_table(chosen)
        head = " ".join(f"{y:>+6.0f}°" for y in YAWS_DEG)
        print(f"right hand turned about the vertical, -15°, held of 9 (TCP 2-4 cm x {n} offsets)")
        print(f"{'object':32s} {head}")
        for name, row in yaws.items():
            print(f"{name:32s} " + " ".join(f"{row[y]:>5d}/9" for y in YAWS_DEG))
    if args.wide:
        table_w = wide_table()
        print("plates 20 cm across lying flat, taken at an edge: held of 100 (5 edge positions x")
        print("TCP 0-3 cm up x 5 tilts)")
        for mm in WIDE_MM:
            print(f"  {mm:2d} mm: fingers beyond the edge {table_w[(mm, True)]:3d}/100, "
                  f"thumb beyond it {table_w[(mm, False)]:3d}/100")  # fmt: skip
    if args.census:
        flat = args.flat if args.flat is not None else (thin if thin is not None else 0.016)
        total, rows = census(args.census, flat)
        print(
            f"seeds 0-{args.census - 1}: {len(rows)} plates start lying flat, thinner than "
            f"{flat * 1000:.0f} mm or wider than {WHOLE_WIDTH * 100:.0f} cm across:"
        )
        for seed, name, tall, why in rows:
            print(f"  seed {seed:3d} {name:12s} {tall * 1000:4.1f} mm high, {why}")
        rest = total - len(rows)
        print(
            f"the other {rest} of {total} objects ({rest / total:.0%}) are the most one-hand "
            "grasps can clear, unless such a plate is first pushed onto another object by chance"
        )
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
