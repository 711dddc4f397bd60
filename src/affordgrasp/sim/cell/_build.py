"""The cell as an MjSpec: the arena (floor, light, tables, boxes), the head camera or the robot,
and the objects, each added by one small function like dm_control's entities in an arena."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray

from affordgrasp.errors import AffordgraspError, InputError
from affordgrasp.geometry import BoxSpec, quaternion_from_matrix
from affordgrasp.sim.camera import R_MUJOCO_OPENCV
from affordgrasp.sim.cell._config import CellConfig
from affordgrasp.sim.objects import ObjectSpec, add_object
from affordgrasp.sim.objects._mujoco import CONTACT_SOLREF

STANDIN_CAMERA = "head_camera"
# Every robot element is named ``armar6/<name>`` (``ArmarLayout(prefix=ROBOT_PREFIX)``).
ROBOT_PREFIX = "armar6/"
SOURCE_BOX = "source_box"
TARGET_BOX = "target_box"

# Where objects wait, weightless and far apart, until they are dropped (see Cell.drop_objects).
PARK_ORIGIN = np.array([-4.0, 0.0, 3.0])
PARK_SPACING = 1.0

_BOX_RGBA = [0.25, 0.35, 0.5, 1.0]
_TABLE_RGBA = [0.55, 0.42, 0.3, 1.0]
_FLOOR_RGBA = [0.45, 0.45, 0.45, 1.0]


def R_robot_opencv(pitch_rad: float) -> NDArray[np.float64]:
    """(3, 3) axes of an OpenCV camera looking along +x, pitched down by ``pitch_rad``."""
    c, s = np.cos(pitch_rad), np.sin(pitch_rad)
    z = np.array([c, 0.0, -s])  # forward
    x = np.array([0.0, -1.0, 0.0])  # image right = robot's right
    return np.stack([x, np.cross(z, x), z], axis=1)


def build_cell_spec(config: CellConfig, objects: Sequence[ObjectSpec]) -> mujoco.MjSpec:
    """The whole cell: arena, robot or stand-in camera, and every object parked for dropping."""
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"object names must be unique in a cell, repeated: {', '.join(dup)}")
    _check_fit(objects, config.source_box)
    spec = mujoco.MjSpec()
    spec.modelname = "affordgrasp_cell"
    _set_options(spec, config)
    _add_arena(spec)
    _add_box_on_table(spec, SOURCE_BOX, config.source_box, config)
    _add_box_on_table(spec, TARGET_BOX, config.target_box, config)
    for k, obstacle in enumerate(config.obstacles):
        _add_obstacle(spec, k, obstacle, config)
    if config.robot:
        _attach_robot(spec, mobile_base=config.mobile_base)
    else:
        _add_standin_camera(spec, config)
    for i, obj in enumerate(objects):
        body = add_object(spec, obj, pos=park_position(i).tolist())
        # Held weightless until released; Cell sets gravcomp to 0 for good when it drops them.
        body.gravcomp = 1.0
    return spec


def _check_fit(objects: Sequence[ObjectSpec], box: BoxSpec) -> None:
    """Every object must fit on the box floor lying down, or it can never be dropped in."""
    diagonal = float(np.hypot(box.size[0], box.size[1]))
    for obj in objects:
        longest = float(obj.extent().max())
        if longest > diagonal:
            raise InputError(
                f"object {obj.name!r} ({obj.source}) is {longest:.3f} m long, more than the "
                f"source box's floor diagonal {diagonal:.3f} m; scale it down (a mesh in mm "
                "needs scale 0.001)"
            )
        if obj.bounding_radius() > PARK_SPACING / 2:
            raise InputError(f"object {obj.name!r} is too large to park ({longest:.3f} m)")


def park_position(i: int) -> NDArray[np.float64]:
    """Waiting position of object ``i``, m, robot frame: behind the robot, high in the air."""
    return PARK_ORIGIN + np.array([0.0, PARK_SPACING * i, 0.0])


def _set_options(spec: mujoco.MjSpec, config: CellConfig) -> None:
    opt = spec.option
    opt.timestep = config.timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = (
        mujoco.mjtCone.mjCONE_ELLIPTIC
        if config.cone == "elliptic"
        else mujoco.mjtCone.mjCONE_PYRAMIDAL
    )
    opt.impratio = config.impratio
    # Newton converges in a few iterations on a pile. Keep MuJoCo's 50 line-search iterations:
    # with 10, elliptic cones at impratio 10 let dropped objects sink through the box floor.
    opt.iterations = 50
    # Contacts couple two bodies of six dofs each: sparse Jacobians make a jammed pile's Newton
    # steps 2x cheaper than MuJoCo's dense default below 60 dofs.
    opt.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
    vis = spec.visual
    vis.global_.offwidth = 1280
    vis.global_.offheight = 960
    vis.map.znear = 0.005  # times the model extent: ~1 cm near plane
    vis.quality.shadowsize = 2048


def _add_arena(spec: mujoco.MjSpec) -> None:
    wb = spec.worldbody
    wb.add_geom(
        name="cell/floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[4.0, 4.0, 0.05],
        rgba=_FLOOR_RGBA,
    )
    wb.add_light(
        name="cell/ceiling",
        pos=[0.6, 0.3, 3.0],
        dir=[0.0, 0.0, -1.0],
        diffuse=[0.6, 0.6, 0.6],
        specular=[0.1, 0.1, 0.1],
        castshadow=True,
    )
    wb.add_light(
        name="cell/fill",
        pos=[-0.5, 1.5, 2.5],
        dir=[0.4, -0.5, -0.7],
        diffuse=[0.3, 0.3, 0.3],
        specular=[0.0, 0.0, 0.0],
        castshadow=False,
    )


def _add_obstacle(spec: mujoco.MjSpec, k: int, box: BoxSpec, config: CellConfig) -> None:
    """A solid static box the robot is not told about (``CellConfig.obstacles``)."""
    quat = [float(np.cos(box.yaw / 2)), 0.0, 0.0, float(np.sin(box.yaw / 2))]
    spec.worldbody.add_geom(
        name=f"cell/obstacle{k}",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=list(box.center),
        quat=quat,
        size=[v / 2 for v in box.size],
        rgba=_TABLE_RGBA,
        friction=[0.6, 0.005, 0.0001],
        margin=config.margin,
        solref=list(CONTACT_SOLREF),
    )


def _add_box_on_table(spec: mujoco.MjSpec, name: str, box: BoxSpec, config: CellConfig) -> None:
    """An open box (floor and four walls of ``config.wall``) around ``box``, on its own table."""
    t = config.wall
    sx, sy, _ = box.size
    quat = [float(np.cos(box.yaw / 2)), 0.0, 0.0, float(np.sin(box.yaw / 2))]
    body = spec.worldbody.add_body(name=f"cell/{name}", pos=list(box.center), quat=quat)
    for part, pos, half in box.wall_parts(t):
        body.add_geom(
            name=f"cell/{name}/{part}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=list(pos),
            size=list(half),
            rgba=_BOX_RGBA,
            friction=[0.6, 0.005, 0.0001],
            margin=config.margin,
            solref=list(CONTACT_SOLREF),
        )
    top_z = box.floor_z - t  # the box stands on the table top
    th = 0.04
    hx, hy = sx / 2 + t + config.table_overhang, sy / 2 + t + config.table_overhang
    table = spec.worldbody.add_body(
        name=f"cell/{name}_table", pos=[box.center[0], box.center[1], 0.0], quat=quat
    )
    table.add_geom(
        name=f"cell/{name}_table/top",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[0, 0, top_z - th / 2],
        size=[hx, hy, th / 2],
        rgba=_TABLE_RGBA,
        margin=config.margin,
        solref=list(CONTACT_SOLREF),
    )
    leg_h = (top_z - th) / 2
    for i, (ex, ey) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        table.add_geom(
            name=f"cell/{name}_table/leg{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[ex * (hx - 0.03), ey * (hy - 0.03), leg_h],
            size=[0.02, 0.02, leg_h],
            rgba=_TABLE_RGBA,
        )


def _add_standin_camera(spec: mujoco.MjSpec, config: CellConfig) -> None:
    R_robot_mjcam = R_robot_opencv(np.deg2rad(config.head_camera_pitch_deg)) @ R_MUJOCO_OPENCV
    head = spec.worldbody.add_body(name="cell/head_standin", pos=list(config.head_camera_pos))
    head.add_camera(
        name=STANDIN_CAMERA,
        quat=quaternion_from_matrix(R_robot_mjcam).tolist(),
        fovy=config.head_camera_fovy_deg,
    )


def _attach_robot(spec: mujoco.MjSpec, *, mobile_base: bool) -> None:
    try:
        from affordgrasp.sim import robot
    except ImportError as e:
        raise AffordgraspError(
            f"CellConfig(robot=True) needs affordgrasp.sim.robot ({e}); use robot=False for an "
            "object-only cell with a stand-in head camera"
        ) from None
    robot_spec = robot.armar6_spec(mobile_base=mobile_base)
    # The cell's options win on attach; the robot takes the same ones first, so a cell built
    # with other physics settings than the robot's defaults has no conflict to warn about.
    for name in ("timestep", "integrator", "cone", "impratio", "iterations", "jacobian"):
        setattr(robot_spec.option, name, getattr(spec.option, name))
    # The robot's base starts at the world origin: the world frame is its odometry frame. Its
    # geoms (contype 2, conaffinity 1) touch the tables and boxes (1, 1); a fixed platform is
    # static like them, and MuJoCo never collides two static bodies.
    frame = spec.worldbody.add_frame(name="cell/robot_base")
    frame.attach_body(robot_spec.worldbody.first_body(), ROBOT_PREFIX, "")


def camera_name(config: CellConfig) -> str:
    """Name of the head camera in the compiled model."""
    return ROBOT_PREFIX + STANDIN_CAMERA if config.robot else STANDIN_CAMERA
