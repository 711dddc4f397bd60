"""``make demo``: the main job, end to end on data this module makes itself.

Renders a cluttered box of six objects from a head camera 1 m away with Kinect-like noise,
writes ten frames as PLY files and a scene.json, runs ``affordgrasp extract`` on them, prints the
affordances and writes a picture.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from affordgrasp.cli import main as cli_main
from affordgrasp.io import SceneSpec, save_scene, write_ply
from affordgrasp.testing import cluttered_box_scene, frame_to_cloud, kinect_noise, render


def make_frames(out: Path, *, seed: int = 7, n_frames: int = 10) -> tuple[list[Path], Path]:
    """Write ``n_frames`` noisy camera-frame PLY files and scene.json into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    sc = cluttered_box_scene(seed)
    frame = render(sc.primitives, sc.intrinsics, sc.T_robot_camera)
    rng = np.random.default_rng(seed)
    paths = []
    for k in range(n_frames):
        noisy = frame.with_depth(kinect_noise(frame.depth, rng))
        p = out / f"frame_{k}.ply"
        write_ply(p, frame_to_cloud(noisy, sc.intrinsics))
        paths.append(p)
    scene_path = out / "scene.json"
    save_scene(SceneSpec(sc.T_robot_camera, sc.box, sc.intrinsics, 0.0001), scene_path)
    return paths, scene_path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="demo-output", help="output folder")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    out = Path(args.out)
    print(f"rendering 10 noisy frames of a cluttered box (seed {args.seed}) into {out}/")
    frames, scene = make_frames(out / "frames", seed=args.seed)
    code = cli_main(
        [
            "extract",
            *map(str, frames),
            "--scene",
            str(scene),
            "--out",
            str(out / "affordances.json"),
            "--picture",
            str(out / "affordances.png"),
        ]
    )
    return code


if __name__ == "__main__":
    sys.exit(main())
