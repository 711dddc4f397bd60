"""Test-wide set-up: MuJoCo renders headless through EGL on these machines (Mesa); the bar
that the operator and console tests pick."""

import pytest
import trimesh

# The package chooses headless OpenGL on import: before any test module imports MuJoCo
# (neither pytest nor trimesh does).
import affordgrasp  # noqa: F401


@pytest.fixture(scope="session")
def bar(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A 20 cm bar, 4.5 cm square: the easiest thing to pick out of a box."""
    path = tmp_path_factory.mktemp("bar") / "bar.stl"
    trimesh.creation.box([0.2, 0.045, 0.045]).export(path)
    return str(path)
