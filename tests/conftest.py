"""Test-wide set-up: MuJoCo renders headless through EGL on these machines (Mesa); the bar
that the operator and console tests pick; the browser and console server of the page's tests
(``_browser.py``)."""

import os
from collections.abc import Iterator
from typing import Any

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


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """Debian's Chromium, headless, under Playwright (one per test module)."""
    import playwright.sync_api as playwright_api

    from _browser import ARGS, CHROMIUM

    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(f"{CHROMIUM} is missing: make install installs Debian's chromium")
    with playwright_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture
def server() -> Iterator[Any]:
    """A console server on a free loopback port, its operator fresh, the token ``TOKEN``."""
    from _browser import TOKEN
    from affordgrasp.console import ConsoleOperator, ConsoleServer

    s = ConsoleServer(ConsoleOperator(), port=0, token=TOKEN)
    s.start()
    yield s
    s.stop()
