"""Synthetic RGB-D scenes with known answers, for tests of perception and affordances.

Usage: ``scene = cluttered_box_scene(seed=3)`` builds the dev scenes' box (inner 0.4 x 0.56 x
0.22 m, centre (0.62, 0, 0.91) m, robot frame, z up) on a table with six random cuboids,
cylinders and pipes, plus a head camera about 1 m above and behind it. ``frame = scene.render()``
(or ``scene.render(noise_rng=np.random.default_rng(0))`` for Kinect-like noise and 1% dropout)
gives ``frame.depth`` (H, W) float32 m, ``frame.rgb``, ``frame.labels`` (H, W) int32 (index into
``scene.primitives``, -1 for nothing; objects are ``scene.object_indices``) and
``frame.normals_camera``. ``cloud = frame_to_cloud(frame, scene.intrinsics)`` is the camera-frame
:class:`~affordgrasp.io.PointCloud` with colours and pixels; the ground-truth label of every
point is ``labels_at(frame, cloud.pixels)`` (survives ``cloud.select``), and
``scene.scene_spec()`` is the matching :class:`~affordgrasp.io.SceneSpec` (``T_robot_camera``,
box, intrinsics). Hand-made scenes: list ``Cuboid``, ``Cylinder``, ``Pipe``, ``Table`` and
``box_walls(box)`` in the robot frame, take a camera from ``head_camera(look_at)`` and call
``render(primitives, intrinsics, T_robot_camera)``; depth is exact camera z at pixel centres.
``segmentation_of(points_0, points_1, ...)`` is a hand-made ``Segmentation`` of point sets.
"""

from affordgrasp.testing._primitives import (
    Cuboid,
    Cylinder,
    Pipe,
    Primitive,
    Table,
    box_walls,
)
from affordgrasp.testing._render import (
    RenderedFrame,
    frame_to_cloud,
    head_camera,
    kinect_noise,
    kinect_sigma,
    labels_at,
    render,
)
from affordgrasp.testing._scenes import DEFAULT_BOX, SyntheticScene, cluttered_box_scene
from affordgrasp.testing._segmented import segmentation_of

__all__ = [
    "DEFAULT_BOX",
    "Cuboid",
    "Cylinder",
    "Pipe",
    "Primitive",
    "RenderedFrame",
    "SyntheticScene",
    "Table",
    "box_walls",
    "cluttered_box_scene",
    "frame_to_cloud",
    "head_camera",
    "kinect_noise",
    "kinect_sigma",
    "labels_at",
    "render",
    "segmentation_of",
]
