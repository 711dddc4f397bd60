"""Per-frame time of the affordgrasp pipeline against an Open3D equivalent, in one run.

The Open3D reference does the nearest equivalent steps (transform, crop, voxel 4 mm, statistical
outlier removal, DBSCAN, oriented boxes of the clusters) on the very same 640x480 frames. The
numbers are medians over all frames; the ratio is what matters (the machines are shared and noisy).

    python bench/bench_pipeline.py [--scenes N] [--frames K] [--dev-scenes DIR]

``--dev-scenes`` takes a folder of scenes in the form of ../shared/data/dev-scenes (depth.png,
rgb.png, scene.json) instead of the synthetic scenes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from affordgrasp.io import PointCloud, SceneSpec, load_scene, read_depth_png
from affordgrasp.pipeline import Pipeline
from affordgrasp.testing import cluttered_box_scene, frame_to_cloud, kinect_noise, render


def synthetic_frames(seed: int, k: int) -> tuple[SceneSpec, list[PointCloud]]:
    sc = cluttered_box_scene(seed)
    frame = render(sc.primitives, sc.intrinsics, sc.T_robot_camera)
    rng = np.random.default_rng(1000 + seed)
    clouds = [
        frame_to_cloud(frame.with_depth(kinect_noise(frame.depth, rng)), sc.intrinsics)
        for _ in range(k)
    ]
    return sc.scene_spec(), clouds


def dev_frames(folder: Path, k: int) -> tuple[SceneSpec, list[PointCloud]]:
    scene = load_scene(folder / "scene.json")
    assert scene.intrinsics is not None
    clean = read_depth_png(
        folder / "depth.png", intrinsics=scene.intrinsics, depth_scale=scene.depth_scale
    )
    rng = np.random.default_rng(4242)
    clouds = []
    for _ in range(k):
        z = clean.points[:, 2].astype(np.float64)
        sigma = 0.0012 + 0.0019 * (z - 0.4) ** 2
        zn = z + rng.normal(0, 1, z.shape) * sigma
        keep = rng.random(z.shape) >= 0.01
        pts = clean.points[keep] * (zn[keep] / z[keep])[:, None]
        clouds.append(
            PointCloud(
                pts.astype(np.float32),
                None,
                clean.pixels[keep] if clean.pixels is not None else None,
            )
        )
    return scene, clouds


def open3d_frame_ms(pc: object, T: np.ndarray, c: np.ndarray, s: np.ndarray) -> float:
    """The Open3D reference steps on one frame (as ../shared/tools/score_extract.py runs them)."""
    import open3d as o3d

    t0 = time.perf_counter()
    p = o3d.geometry.PointCloud(pc).transform(T)
    p = p.crop(o3d.geometry.AxisAlignedBoundingBox(c - s / 2 + 0.008, c + s / 2))
    p = p.voxel_down_sample(0.004)
    p, _ = p.remove_statistical_outlier(20, 2.0)
    lab = np.array(p.cluster_dbscan(eps=0.008, min_points=10))
    for k in range(lab.max() + 1 if len(lab) else 0):
        idx = np.where(lab == k)[0]
        if len(idx) > 30:
            p.select_by_index(idx).get_oriented_bounding_box()
    return (time.perf_counter() - t0) * 1000


def timed_pair(scene: SceneSpec, clouds: list[PointCloud]) -> tuple[list[float], list[float]]:
    """Per-frame ms of affordgrasp and of Open3D, alternating frame by frame so that both see
    the same machine load."""
    import open3d as o3d

    T = scene.T_robot_camera.as_matrix()
    c, s = np.array(scene.box.center), np.array(scene.box.size)
    pcs = []
    for cl in clouds:
        pc = o3d.geometry.PointCloud()
        pc.points = o3d.utility.Vector3dVector(cl.points.astype(np.float64))
        pcs.append(pc)
    pipe = Pipeline(scene)
    pipe.process(clouds[0])  # warm-up (imports, caches)
    open3d_frame_ms(pcs[0], T, c, s)
    pipe.reset()
    ours, ref = [], []
    for cl, pc in zip(clouds, pcs, strict=True):
        ours.append(pipe.process(cl).processing_ms)
        ref.append(open3d_frame_ms(pc, T, c, s))
    return ours, ref


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenes", type=int, default=4, help="synthetic scenes (default 4)")
    ap.add_argument("--frames", type=int, default=10, help="noisy frames per scene (default 10)")
    ap.add_argument(
        "--dev-scenes", type=Path, help="folder of dev scenes instead of synthetic ones"
    )
    args = ap.parse_args(argv)
    try:
        import open3d  # noqa: F401
    except ImportError:
        print(
            "open3d is not installed: run `make bench` (it installs the bench extra)",
            file=sys.stderr,
        )
        return 2
    if args.dev_scenes:
        sources = [dev_frames(d, args.frames) for d in sorted(args.dev_scenes.glob("scene_*"))]
    else:
        sources = [synthetic_frames(seed, args.frames) for seed in range(args.scenes)]
    ours_all, ref_all = [], []
    print(f"{'scene':>6} {'points':>8} {'affordgrasp ms':>15} {'open3d ms':>10} {'ratio':>6}")
    for i, (scene, clouds) in enumerate(sources):
        ours, ref = timed_pair(scene, clouds)
        ours_all += ours
        ref_all += ref
        print(
            f"{i:>6} {len(clouds[0]):>8} {np.median(ours):>15.2f} {np.median(ref):>10.2f} "
            f"{np.median(ref) / np.median(ours):>5.2f}x"
        )
    mo, mr = float(np.median(ours_all)), float(np.median(ref_all))
    print(
        json.dumps(
            {
                "affordgrasp_median_ms": round(mo, 3),
                "open3d_median_ms": round(mr, 3),
                "speedup": round(mr / mo, 3),
                "affordgrasp_fps": round(1000 / mo, 1),
                "frames": len(ours_all),
            }
        )
    )
    print(
        f"affordgrasp is {mr / mo:.2f}x the speed of the Open3D equivalent (target >= 2x, aim 3x)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
