"""``affordgrasp console``, the command: run as a user runs it (a real process on a free
loopback port), and its arguments."""

from __future__ import annotations

import re
import subprocess
import sys
import urllib.error
import urllib.request
from typing import Any

import pytest

_direct = urllib.request.build_opener(urllib.request.ProxyHandler({}))  # no proxy for loopback


def test_the_console_command_prints_a_url_whose_token_opens_it() -> None:
    """``affordgrasp console`` binds loopback, generates a token and prints the URL to open;
    that URL is served, the same path without the token is not."""
    p = subprocess.Popen(
        [sys.executable, "-m", "affordgrasp.cli", "console", "--port", "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert p.stdout is not None
        line = p.stdout.readline()
        m = re.fullmatch(r"console: open http://127\.0\.0\.1:(\d+)/\?token=([\w-]{20,})\n", line)
        assert m, line
        port, token = int(m.group(1)), m.group(2)
        base = f"http://127.0.0.1:{port}"
        with _direct.open(f"{base}/?token={token}", timeout=5) as r:
            assert r.status == 200
        with pytest.raises(urllib.error.HTTPError) as e:
            _direct.open(f"{base}/", timeout=5)
        assert e.value.code == 401
    finally:
        p.terminate()
        p.wait(timeout=10)


def test_the_console_command_says_when_the_pages_modules_are_not_installed(
    tmp_path: Any,
) -> None:
    """Started on a node_modules folder without the page's packages, the command says which
    the page cannot load and how to install them (the page would otherwise stay blank); a
    folder that is not there is refused before anything listens."""
    command = [sys.executable, "-m", "affordgrasp.cli", "console", "--port", "0"]
    p = subprocess.Popen(
        [*command, "--web-modules", str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert p.stdout is not None and p.stderr is not None
        assert p.stdout.readline().startswith("console: open http://127.0.0.1:")
        warning = p.stderr.readline()
        missing = warning.partition("cannot load ")[2].partition(" from ")[0].split(", ")
        assert "three" in missing and "npm ci" in warning, warning
    finally:
        p.terminate()
        p.wait(timeout=10)
    gone = subprocess.run(
        [*command, "--web-modules", str(tmp_path / "nowhere")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert gone.returncode != 0 and "no such folder" in gone.stderr, gone.stderr


def test_the_console_commands_episode_is_the_one_its_arguments_ask_for() -> None:
    """``affordgrasp console --sim`` runs the episode ``run`` would: objects, set and the
    platform's mobility as given (the view then shows the platform drive)."""
    from affordgrasp.cli import build_parser
    from affordgrasp.commands.console import episode_config

    args = build_parser().parse_args(
        ["console", "--sim", "--mobile", "--n-objects", "3", "--object-set", "paper"]
    )
    config = episode_config(args)
    assert (config.mobile, config.n_objects, config.object_set) == (True, 3, "paper")
    assert not episode_config(build_parser().parse_args(["console", "--sim"])).mobile


@pytest.mark.parametrize(
    ("option", "bad", "says"),
    [
        ("--port", "http", "an integer 0-65535"),
        ("--port", "70000", "an integer 0-65535"),
        ("--voxel", "fine", "a number of metres"),
        ("--voxel", "0.5", "in (0, 0.2] m"),
        ("--voxel", "nan", "in (0, 0.2] m"),
        ("--speed", "fast", "a number"),
        ("--speed", "-1", ">= 0"),
        ("--speed", "inf", ">= 0"),
    ],
)
def test_a_bad_number_is_refused_in_one_line_saying_what_it_must_be(
    option: str, bad: str, says: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from affordgrasp.cli import build_parser

    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["console", option, bad])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert option in err and f"must be {says}" in err and bad in err, err
    assert len(err.strip().splitlines()) == 1, err
