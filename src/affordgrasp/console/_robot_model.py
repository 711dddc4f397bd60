"""ARMAR-6's model for the console's 3D view: a URDF made at run time from the ``armar``
package, and the mesh files it names.

Nothing of the package is copied into this repository: :func:`view_model` reads its URDF
where it is installed, and the server serves the package's own mesh files, only those the
view's URDF names (``/robot/mesh/NAME``), behind the token as every request.

The view is for thin links, so each link is drawn with the package's collision mesh (STL,
about 250 kB for the whole robot; the hands' are small OBJs) instead of its visual one
(textured OBJs, about 28 MB, 13 MB for the platform alone). The changes to the URDF:

- visuals: each link's visual is its collision mesh, at the collision's origin; the
  collisions and the inertials are dropped (the view neither collides nor moves masses);
- mesh filenames: relative to the URDF's own URL, ``mesh/NAME`` (so ``/robot/mesh/NAME``
  beside ``/robot/armar6.urdf``);
- the head's pan and tilt joints, which the package welds, are added where the simulator adds
  them (``sim.robot._armar6``): both at the head link's origin, pan about its y axis (the
  robot's z), then tilt about its x axis, named as ``affordgrasp.robot.HEAD_JOINTS``;
- commas inside ``rpy`` values (the package has one) become spaces.

The URDF's root link ``world`` is the robot frame (z up, x forward, origin on the floor under
the platform's centre), the platform hanging from it turned -90° about z as in the package;
the page poses that root at the platform's odometry. The package's rigid hands are kept: the
simulator's articulated hand (MuJoCo only) stands where they are, its flange where they start.
"""

from __future__ import annotations

import functools
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from affordgrasp.errors import InputError
from affordgrasp.robot._joints import HEAD_JOINTS, HEAD_PAN_RANGE, HEAD_TILT_RANGE

URDF_PATH = "/robot/armar6.urdf"
MESH_PATH = "/robot/mesh/"
_MESH_REL = "mesh/"  # the filenames in the URDF, relative to URDF_PATH

# The neck's last fixed joint in the package; replaced by the head's pan and tilt.
_HEAD_JOINT = "upper_neck_joint"
_PAN_LINK = "head_pan_link"


class ViewModelError(InputError):
    """The ``armar`` package (ARMAR-6's URDF and meshes) is not installed, or not as expected."""


@dataclass(frozen=True)
class ViewModel:
    """The robot as the page draws it.

    Attributes:
        urdf: The view's URDF, XML text.
        meshes: Mesh name (as ``/robot/mesh/NAME`` serves it) -> the package's file.
    """

    urdf: str = field(repr=False)
    meshes: MappingProxyType[str, Path]

    def mesh_file(self, name: str) -> Path | None:
        """The file ``/robot/mesh/{name}`` serves, or None when the URDF names no such mesh."""
        return self.meshes.get(name)


def _armar_urdf(robot: str) -> Path:
    try:
        import armar.urdf_provider as provider
    except ImportError:
        raise ViewModelError(
            "the robot's model needs the 'armar' package (ARMAR-6's URDF and meshes): install "
            "the sim extra, pip install -e '.[sim]'"
        ) from None
    try:
        return Path(provider.get_path_to_urdf_file(robot))
    except ValueError as e:
        raise ViewModelError(str(e)) from None


@functools.lru_cache(maxsize=2)
def view_model(robot: str = "armar6") -> ViewModel:
    """The view's URDF of ``robot`` from the installed ``armar`` package (made once)."""
    src = _armar_urdf(robot)
    try:
        root = ET.parse(src).getroot()
    except ET.ParseError as e:
        raise ViewModelError(f"{src}: not a readable URDF: {e}") from None
    package_parent = src.parents[3]  # package://armar/... is relative to it
    for origin in root.iter("origin"):
        for key in ("rpy", "xyz"):
            if key in origin.attrib:
                origin.attrib[key] = " ".join(re.split(r"[,\s]+", origin.attrib[key].strip()))
    meshes: dict[str, Path] = {}
    for link in root.findall("link"):
        _collision_as_visual(link, package_parent, meshes, src)
    _add_head_joints(root, src)
    ET.indent(root)
    return ViewModel(ET.tostring(root, encoding="unicode"), MappingProxyType(meshes))


def _collision_as_visual(
    link: ET.Element, package_parent: Path, meshes: dict[str, Path], src: Path
) -> None:
    """The link's visual becomes its collision mesh (renamed to the mesh route)."""
    collision = link.find("collision")
    for element in link.findall("collision") + link.findall("visual") + link.findall("inertial"):
        link.remove(element)
    if collision is None:
        return
    mesh = collision.find("geometry/mesh")
    if mesh is None:
        return
    filename = mesh.attrib.get("filename", "")
    path = package_parent / filename.removeprefix("package://")
    if not path.is_file():
        raise ViewModelError(f"{src}: mesh {filename!r} not found at {path}")
    name = path.name
    if meshes.get(name, path) != path:
        raise ViewModelError(f"{src}: two meshes are named {name!r}")
    meshes[name] = path
    mesh.attrib["filename"] = _MESH_REL + name
    visual = ET.SubElement(link, "visual")
    visual.extend(list(collision))


def _add_head_joints(root: ET.Element, src: Path) -> None:
    """The welded head joint becomes pan (about the head link's y) then tilt (about its x)."""
    joint = next((j for j in root.findall("joint") if j.attrib.get("name") == _HEAD_JOINT), None)
    if joint is None:
        raise ViewModelError(f"{src}: no joint {_HEAD_JOINT!r}; is 'armar' too new?")
    head = joint.find("child")
    assert head is not None
    pan, tilt = HEAD_JOINTS
    joint.attrib.update(name=pan, type="revolute")
    head_link = head.attrib["link"]
    head.attrib["link"] = _PAN_LINK
    _joint_parts(joint, axis="0 1 0", limits=HEAD_PAN_RANGE)
    ET.SubElement(root, "link", name=_PAN_LINK)
    second = ET.SubElement(root, "joint", name=tilt, type="revolute")
    ET.SubElement(second, "parent", link=_PAN_LINK)
    ET.SubElement(second, "child", link=head_link)
    ET.SubElement(second, "origin", xyz="0 0 0", rpy="0 0 0")
    _joint_parts(second, axis="1 0 0", limits=HEAD_TILT_RANGE)


def _joint_parts(joint: ET.Element, *, axis: str, limits: tuple[float, float]) -> None:
    ET.SubElement(joint, "axis", xyz=axis)
    lower, upper = (str(v) for v in limits)
    ET.SubElement(joint, "limit", lower=lower, upper=upper, effort="20", velocity="2")
