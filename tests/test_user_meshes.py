"""The user-mesh set for campaigns (bench/user_meshes.py): real STL files the loader takes."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import user_meshes
from affordgrasp.sim.objects import load_object


def test_the_user_meshes_are_closed_solids_the_object_loader_takes(tmp_path: Path) -> None:
    """Six STL files, each a closed solid of its part's size, loaded as a user object (its
    hull, to keep the test fast) with the same extent."""
    paths = user_meshes.write(tmp_path / "meshes")
    assert sorted(p.stem for p in paths) == sorted(user_meshes.parts())
    assert len(paths) == 6
    for path in paths:
        mesh = user_meshes.parts()[path.stem]
        obj = load_object(path, decomposition="hull")
        v = obj.visual.vertices
        np.testing.assert_allclose(v.max(axis=0) - v.min(axis=0), mesh.extents, atol=1e-4)
        assert obj.mass > 0


def test_a_lathe_profile_becomes_a_closed_solid_of_positive_volume() -> None:
    """The flanged stub's outline, revolved: watertight, and its volume is the pipe's wall plus
    the flange's ring (Pappus) within 2%."""
    stub = user_meshes.parts()["flanged_stub"]
    assert stub.is_watertight
    expected = np.pi * (0.04**2 - 0.016**2) * 0.01 + np.pi * (0.02**2 - 0.016**2) * 0.11
    assert stub.volume == pytest.approx(expected, rel=0.02)
