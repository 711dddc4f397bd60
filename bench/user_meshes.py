"""Write a set of mesh files of parts the object generator does not make, for campaigns with
user meshes (issue 13: "User meshes (--objects): the same").

The parts are what a decommissioning crew finds in a box besides straight pipes, elbows, tees and
cable canals: a flange, a gasket ring, a flanged pipe stub, a hexagonal bar, a junction box and a
pipe reducer. They are built with trimesh (lathe profiles, extrusions, primitives) and written as
STL, in metres, so that ``bench_episodes.py --objects DIR/*.stl`` loads them as a user would.

    python bench/user_meshes.py OUT_DIR
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import trimesh


def _lathe(profile: Sequence[tuple[float, float]], sections: int = 48) -> trimesh.Trimesh:
    """A solid of revolution about z from a (radius, z) outline, m, counter-clockwise; the
    outline is closed here."""
    loop = np.asarray([*profile, profile[0]], dtype=np.float64)
    return trimesh.creation.revolve(loop, sections=sections)


def parts() -> dict[str, trimesh.Trimesh]:
    """The meshes by file stem."""
    r_pipe, r_bore, r_flange = 0.02, 0.016, 0.04
    stub = [  # (r, z), counter-clockwise: a hollow pipe 12 cm long with a 1 cm flange at z=0
        (r_bore, 0.0),
        (r_flange, 0.0),
        (r_flange, 0.01),
        (r_pipe, 0.01),
        (r_pipe, 0.12),
        (r_bore, 0.12),
    ]
    reducer = [(0.026, 0.0), (0.03, 0.0), (0.015, 0.08), (0.011, 0.08)]
    return {
        "flange": trimesh.creation.annulus(r_min=0.03, r_max=0.06, height=0.015, sections=48),
        "gasket_ring": trimesh.creation.torus(major_radius=0.05, minor_radius=0.012),
        "flanged_stub": _lathe(stub),
        "hex_bar": trimesh.creation.cylinder(radius=0.02, height=0.14, sections=6),
        "junction_box": trimesh.creation.box(extents=(0.15, 0.08, 0.05)),
        "reducer": _lathe(reducer),
    }


def write(out: Path) -> list[Path]:
    """Write every part as ``out/<stem>.stl``; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem, mesh in parts().items():
        if not (mesh.is_watertight and mesh.volume > 0):
            raise RuntimeError(f"{stem}: the mesh is not a closed solid")
        path = out / f"{stem}.stl"
        mesh.export(path)
        paths.append(path)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("out", type=Path, help="directory to write the STL files into")
    args = ap.parse_args(argv)
    for path in write(args.out):
        m = trimesh.load_mesh(path)
        size = " x ".join(f"{v * 100:.1f}" for v in m.extents)
        print(f"{path}  {size} cm, {m.volume * 1e6:.0f} cm³")
    return 0


if __name__ == "__main__":
    sys.exit(main())
