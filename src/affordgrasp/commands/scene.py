"""``affordgrasp scene``: build a cluttered box in the simulated cell and record it like the robot.

Writes, into DIR (atomically: a temporary folder beside DIR, renamed into place when complete):
``frame_0.ply`` ... (noisy binary PLY, camera frame), ``rgb.png``, ``depth.png`` (clean depth,
16 bit, ``depth_scale`` 0.0001 m, as in the dev scenes), ``labels.npy`` (object index seen at each
pixel, −1 for none) and ``scene.json`` (camera pose, box, intrinsics, plus ground truth).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from affordgrasp.commands._args import seed
from affordgrasp.errors import AffordgraspError, InputError

DEPTH_SCALE = 0.0001


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "scene",
        help="drop objects into the simulated box, settle them and record RGB-D frames",
        description="Build and settle a cluttered box in the MuJoCo work cell and write what the "
        "head camera sees (noisy PLY frames, rgb.png, depth.png) with scene.json.",
    )
    p.add_argument("--seed", type=seed, required=True, help="same seed, same scene")
    p.add_argument(
        "--objects",
        nargs="+",
        default=[],
        metavar="FILE",
        help="user objects: OBJ/STL/PLY/OFF/GLB meshes or URDF files with a mesh; they count "
        "towards --n-objects",
    )
    p.add_argument("--scale", type=float, default=1.0, help="scale of the --objects files")
    p.add_argument(
        "--n-objects", type=int, default=6, help="objects in the box (default 6, as in the paper)"
    )
    p.add_argument(
        "--kinds", nargs="+", metavar="KIND", help="generated kinds to draw from (default: all)"
    )
    p.add_argument(
        "--object-set",
        choices=("full", "paper"),
        help="generated kinds as a named set: full (every kind) or paper (pipes, elbows, "
        "tees, cable canals); --kinds overrides it",
    )
    p.add_argument("--frames", type=int, default=10, help="noisy frames to write (default 10)")
    p.add_argument(
        "--no-robot",
        dest="robot",
        action="store_false",
        help="leave ARMAR-6 out and use a stand-in head camera at its camera pose (faster)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--overwrite", action="store_true", help="replace DIR if it exists")
    p.add_argument("--picture", metavar="PATH", help="PNG overview of the cell")
    p.set_defaults(func=run)


def _say(msg: str) -> None:
    print(f"scene: {msg}", flush=True)


def run(args: argparse.Namespace) -> int:
    from PIL import Image

    from affordgrasp.geometry import BoxSpec
    from affordgrasp.io import SceneSpec, save_scene, write_depth_png, write_ply
    from affordgrasp.sim.camera import RGBDCamera, render_overview
    from affordgrasp.sim.cell import CellConfig, build_scene
    from affordgrasp.sim.objects import generate_objects, load_object, object_set_kinds

    out = Path(args.out)
    if args.n_objects < 0 or args.frames < 1:
        raise InputError("--n-objects must be >= 0 and --frames >= 1")
    if out.exists() and not args.overwrite and not _empty_dir(out):
        what = "a folder with files in it" if out.is_dir() else "a file"
        raise InputError(f"{out} exists and is {what}; pass --overwrite to replace it")
    t0 = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    config = CellConfig(robot=args.robot)
    objects = []
    for i, f in enumerate(args.objects):
        _say(f"loading {f}")
        obj = load_object(f, scale=args.scale)  # decomposition seed fixed: cacheable per mesh
        obj = obj.renamed(f"user{i}_{obj.name}")
        for note in obj.notes:
            _say(f"  {obj.name}: {note}")
        objects.append(obj)
    n_gen = max(args.n_objects - len(objects), 0)
    box: BoxSpec = config.source_box
    max_extent = min(0.35, 0.9 * float(np.hypot(box.size[0], box.size[1])))
    kinds = args.kinds or (object_set_kinds(args.object_set) if args.object_set else None)
    objects += generate_objects(rng, n_gen, kinds=kinds, max_extent=max_extent)
    _say(f"dropping {len(objects)} objects into the box (seed {args.seed})")
    cell, records = build_scene(objects, seed=rng, config=config)
    for r in records:
        where = "in the box" if r.in_box else "OUTSIDE the box"
        _say(f"  {r.name}: {r.drops} drop(s), {r.settle_time:.2f} s simulated, {where}")
    warnings = cell.warnings()
    if warnings:
        _say(f"MuJoCo warnings while settling: {warnings}")
    _say(f"settled after {cell.time:.2f} s simulated, {time.perf_counter() - t0:.2f} s wall")

    with RGBDCamera(cell.model, cell.camera) as camera:
        rgb, depth = camera.render(cell.data)
        assert rgb is not None  # a camera with colour (the default)
        seg = camera.render_segmentation(cell.data)
        frames = camera.capture_many(cell.data, args.frames, rng)
        intrinsics = camera.intrinsics
        noise = camera.noise
    labels = _labels(cell, seg)
    states = cell.object_states()
    T_robot_camera = cell.T_robot_camera()

    objects_json: list[dict[str, Any]] = []
    for i, (obj, st) in enumerate(zip(cell.objects, states, strict=True)):
        d = st.to_dict()
        d.update(
            kind=obj.kind,
            material=obj.material,
            mass=obj.mass,
            friction=obj.friction,
            visible_pixels=int((labels == i).sum()),
        )
        if obj.notes:
            d["notes"] = list(obj.notes)
        objects_json.append(d)
    extra: dict[str, Any] = {
        "generator": "affordgrasp scene",
        "seed": args.seed,
        "camera": cell.camera,
        "robot": bool(args.robot),
        "frames": [f"frame_{k}.ply" for k in range(args.frames)],
        "depth_png": "clean rendered depth; the PLY frames carry the sensor noise",
        "depth_noise": {
            "sigma_base": noise.sigma_base,
            "sigma_quadratic": noise.sigma_quadratic,
            "z_ref": noise.z_ref,
            "dropout": noise.dropout,
            "edge_dropout": noise.edge_dropout,
        },
        "ground_truth_note": "objects and labels.npy are simulator ground truth, for scoring only",
        "target_box": config.target_box.to_dict(),
        "objects": objects_json,
    }
    spec = SceneSpec(T_robot_camera, config.source_box, intrinsics, DEPTH_SCALE, extra)

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        for k, frame in enumerate(frames):
            write_ply(tmp / f"frame_{k}.ply", frame.to_point_cloud(frame="camera"))
        _say(f"wrote {len(frames)} noisy frames of {frames[0].depth.size} pixels")
        Image.fromarray(rgb).save(tmp / "rgb.png")
        write_depth_png(tmp / "depth.png", depth, DEPTH_SCALE)
        np.save(tmp / "labels.npy", labels)
        save_scene(spec, tmp / "scene.json")
        overview = render_overview(cell.model, cell.data) if args.picture else None
        os.chmod(tmp, 0o755)
        _replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _say(f"wrote {out} in {time.perf_counter() - t0:.2f} s")
    if overview is not None:
        _save_png_atomic(Path(args.picture), overview)
        _say(f"wrote the overview picture {args.picture}")
    outside = [r.name for r in records if not r.in_box]
    if outside:
        print(f"scene: warning: outside the box: {', '.join(outside)}", file=sys.stderr)
    return 0


def _empty_dir(path: Path) -> bool:
    return path.is_dir() and not any(path.iterdir())


def _labels(cell: Any, seg: NDArray[np.int32]) -> NDArray[np.int16]:
    """(H, W) int16 index into ``cell.objects`` of the object seen at each pixel, −1 for none."""
    from affordgrasp.sim.objects import body_name

    body_to_obj = np.full(cell.model.nbody, -1, dtype=np.int16)
    for i, obj in enumerate(cell.objects):
        body_to_obj[cell.model.body(body_name(obj)).id] = i
    labels = np.full(seg.shape, -1, dtype=np.int16)
    seen = seg >= 0
    labels[seen] = body_to_obj[cell.model.geom_bodyid[seg[seen]]]
    return labels


def _save_png_atomic(path: Path, image: NDArray[np.uint8]) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        Image.fromarray(image).save(tmp, format="PNG")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _replace_dir(tmp: Path, out: Path) -> None:
    """Move the complete ``tmp`` folder to ``out``; an old ``out`` is removed only afterwards."""
    if not out.exists():
        os.replace(tmp, out)
        return
    if not out.is_dir():
        raise AffordgraspError(f"{out} exists and is not a folder")
    old = out.with_name(f".{out.name}.old-{os.getpid()}")
    os.replace(out, old)
    try:
        os.replace(tmp, out)
    except BaseException:
        os.replace(old, out)
        raise
    shutil.rmtree(old, ignore_errors=True)
