"""ARMAR-6's URDF from the ``armar`` package, cleaned at run time so that MuJoCo loads it.

The package's files are never copied into this repository: the cleaned URDF is written into
a cache directory (``$AFFORDGRASP_CACHE`` or ``~/.cache/affordgrasp``), keyed by the package
version, by where the package is installed and by ``CLEANER_VERSION``, and it points at the
package's own mesh files (absolute paths, hence the install location in the key: two
virtual environments share one cache).
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path

import numpy as np

from affordgrasp.sim.robot._errors import RobotModelError

# Bump when the cleaning changes, so stale cached files are not reused.
CLEANER_VERSION = 1

# Links the cell does not need: the URDF's rigid hands (replaced by an articulated hand).
_DROPPED_LINKS = ("hand_fixed_r0", "hand_fixed_r1")

_MIN_INERTIA = 1e-6  # kg m², floor for eigenvalues of repaired inertia tensors


def _armar():  # type: ignore[no-untyped-def]
    try:
        import armar.urdf_provider
    except ImportError:
        raise RobotModelError(
            "the ARMAR-6 model needs the 'armar' package (URDF and meshes, CC BY-NC 4.0); "
            "install the sim extra: pip install -e '.[sim]'"
        ) from None
    return armar.urdf_provider


def cache_dir() -> Path:
    """Writable directory for generated model files ($AFFORDGRASP_CACHE or ~/.cache)."""
    env = os.environ.get("AFFORDGRASP_CACHE")
    candidates = [Path(env)] if env else []
    candidates += [
        Path.home() / ".cache" / "affordgrasp",
        Path(tempfile.gettempdir()) / "affordgrasp",
    ]
    for d in candidates:
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(d, os.W_OK):
            return d
    raise RobotModelError(
        f"no writable cache directory among {[str(c) for c in candidates]}; set AFFORDGRASP_CACHE"
    )


def cleaned_urdf(robot: str = "armar6") -> Path:
    """Path of the cleaned URDF of ``robot`` (built on first use, then reused).

    Fixes: commas inside ``rpy`` values, ``package://`` mesh paths (made absolute, pointing
    into the installed package), inertia tensors that are not positive definite (projected
    onto the nearest valid one), and drops the rigid hands.
    """
    provider = _armar()
    try:
        src = Path(provider.get_path_to_urdf_file(robot))
    except ValueError as e:
        raise RobotModelError(str(e)) from None
    try:
        version = metadata.version("armar")
    except metadata.PackageNotFoundError:
        version = "unknown"
    where = hashlib.sha1(str(src.resolve()).encode()).hexdigest()[:12]
    out = cache_dir() / f"armar-{version}" / f"{robot}-clean-v{CLEANER_VERSION}-{where}.urdf"
    if out.is_file() and out.stat().st_mtime >= src.stat().st_mtime:
        return out
    text = _clean(src)
    out.parent.mkdir(parents=True, exist_ok=True)
    # Write then rename, so parallel test workers never read a half-written file.
    fd, tmp = tempfile.mkstemp(dir=out.parent, suffix=".urdf")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, out)
    return out


def _clean(src: Path) -> str:
    try:
        root = ET.parse(src).getroot()
    except ET.ParseError as e:
        raise RobotModelError(f"{src}: not a readable URDF: {e}") from None
    # package://armar/... is relative to the directory that holds the armar package.
    package_parent = src.parents[3]
    for origin in root.iter("origin"):
        for key in ("rpy", "xyz"):
            if key in origin.attrib:
                origin.attrib[key] = " ".join(re.split(r"[,\s]+", origin.attrib[key].strip()))
    for mesh in root.iter("mesh"):
        name = mesh.attrib.get("filename", "")
        path = package_parent / name.removeprefix("package://")
        if not path.is_file():
            raise RobotModelError(f"{src}: mesh {name!r} not found at {path}")
        mesh.attrib["filename"] = str(path)
    for inertia in root.iter("inertia"):
        _repair_inertia(inertia)
    for link in list(root.findall("link")):
        if link.attrib.get("name") in _DROPPED_LINKS:
            root.remove(link)
    for joint in list(root.findall("joint")):
        child = joint.find("child")
        if child is not None and child.attrib.get("link") in _DROPPED_LINKS:
            root.remove(joint)
    # MuJoCo's URDF extension: keep every link as a body and visual geoms, absolute paths.
    ext = ET.Element("mujoco")
    ET.SubElement(
        ext,
        "compiler",
        strippath="false",
        fusestatic="false",
        discardvisual="false",
        balanceinertia="true",
    )
    root.insert(0, ext)
    return ET.tostring(root, encoding="unicode")


def _repair_inertia(inertia: ET.Element) -> None:
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    v = {k: float(inertia.attrib.get(k, 0.0)) for k in keys}
    full = np.array(
        [
            [v["ixx"], v["ixy"], v["ixz"]],
            [v["ixy"], v["iyy"], v["iyz"]],
            [v["ixz"], v["iyz"], v["izz"]],
        ]
    )
    w, U = np.linalg.eigh(full)
    if w.min() > _MIN_INERTIA:
        return
    # Nearest symmetric positive-definite tensor (eigenvalues clipped), then raise the small
    # principal moments so they obey the triangle inequality a rigid body's moments obey.
    w = np.maximum(w, _MIN_INERTIA)
    w = np.maximum(w, 0.5 * w.max())
    fixed = U @ np.diag(w) @ U.T
    for k, (i, j) in zip(keys, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)), strict=True):
        inertia.attrib[k] = f"{fixed[i, j]:.9g}"
