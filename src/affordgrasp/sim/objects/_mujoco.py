from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from affordgrasp.sim._timestep import TIMESTEP
from affordgrasp.sim.objects._spec import ObjectSpec

BODY_PREFIX = "obj/"

# Contacts see each other 0.5 mm early (MuJoCo adds both geoms' margins: a pile rests ~1 mm apart).
OBJECT_MARGIN = 0.0005
# Stiff contacts (time constant two physics steps, the least MuJoCo allows; critically damped):
# a plate dropped 5 cm sinks ~1 mm on impact, where MuJoCo's default (0.02, 1) lets thin walls
# sink through each other.
CONTACT_SOLREF = (2 * TIMESTEP, 1.0)

_SHAPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}

# Geom group of collision parts that stand in for a visual mesh: hidden from cameras by default.
COLLISION_ONLY_GROUP = 3


def body_name(obj: ObjectSpec) -> str:
    """MuJoCo body name of an object."""
    return BODY_PREFIX + obj.name


def add_object(
    spec: mujoco.MjSpec,
    obj: ObjectSpec,
    *,
    pos: Sequence[float] = (0.0, 0.0, 0.0),
    quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    margin: float = OBJECT_MARGIN,
) -> mujoco.MjsBody:
    """Add ``obj`` as a free body of ``spec``'s world at ``pos`` (m) and ``quat`` (``wxyz``).

    Each collision part gets the object's mass share by volume. A user object's visual mesh is
    rendered but carries no mass and no contacts; its convex parts then go to a hidden group.
    """
    body = spec.worldbody.add_body(name=body_name(obj), pos=list(pos), quat=list(quat))
    body.add_freejoint(name=body_name(obj) + "/free")
    volumes = np.array([p.volume() for p in obj.parts])
    masses = obj.mass * volumes / volumes.sum()
    rgba = list(obj.color)
    for i, (part, mass) in enumerate(zip(obj.parts, masses, strict=True)):
        geom = body.add_geom(
            name=f"{body_name(obj)}/part{i}",
            type=_SHAPES[part.shape],
            pos=list(part.pos),
            quat=list(part.quat),
            rgba=rgba,
            mass=float(mass),
            friction=[obj.friction, 0.005, 0.0001],
            margin=margin,
            solref=list(CONTACT_SOLREF),
        )
        if part.shape == "mesh":
            assert part.mesh is not None
            mesh_name = f"{body_name(obj)}/hull{i}"
            spec.add_mesh(
                name=mesh_name,
                uservert=part.mesh.vertices.reshape(-1).tolist(),
                inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX,
            )
            geom.meshname = mesh_name
        else:
            geom.size = list(part.size)
        if obj.visual is not None:
            geom.group = COLLISION_ONLY_GROUP
    if obj.visual is not None:
        mesh_name = f"{body_name(obj)}/visual"
        spec.add_mesh(
            name=mesh_name,
            uservert=obj.visual.vertices.reshape(-1).tolist(),
            userface=obj.visual.faces.reshape(-1).tolist(),
            inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL,
        )
        body.add_geom(
            name=f"{body_name(obj)}/visual",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh_name,
            rgba=rgba,
            contype=0,
            conaffinity=0,
            density=0.0,
            group=0,
        )
    return body
