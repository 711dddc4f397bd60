"""``affordgrasp extract``: steps I-III and the temporal filter over a sequence of frames."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("extract", help="grasp affordances from RGB-D frames of a box")
    p.add_argument("frames", nargs="+", metavar="FRAME", help="PLY, PCD, NPZ or depth PNG files")
    p.add_argument("--scene", required=True, help="scene.json (camera pose, box, intrinsics)")
    p.add_argument("--out", required=True, help="output JSON with the filtered affordances")
    p.add_argument("--picture", help="PNG that draws the affordances as hands")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    raise NotImplementedError("extract is being built")
