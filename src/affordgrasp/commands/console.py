"""``affordgrasp console``: the operator console's server, with the simulated cell behind it."""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path
from typing import Any

from affordgrasp.commands._args import bounded, seed
from affordgrasp.errors import InputError
from affordgrasp.loop import MODES

LOOPBACK = ("127.0.0.1", "localhost", "::1")


# A TCP port (0: any free one).
port = bounded(int, lambda v: 0 <= v < 65536, "an integer 0-65535")
# A voxel edge in metres: positive, at most 0.2 m (coarser shows no object).
voxel = bounded(float, lambda v: 0 < v <= 0.2, "in (0, 0.2] m", read_as="a number of metres")
# A pace: simulated seconds per wall second (0: unpaced).
speed = bounded(
    float, lambda v: 0 <= v < float("inf"), ">= 0 (0: as fast as it goes)", read_as="a number"
)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "console",
        help="serve the operator console (websocket) for a browser; --sim runs the cell behind it",
        description="Serve the operator console: the robot loop's operator is whoever connects "
        "to the websocket with the token. With --sim, one episode in the simulated cell runs "
        "behind it, as `affordgrasp run` would with this operator.",
    )
    p.add_argument("--sim", action="store_true", help="run the simulated cell behind it")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind (default 127.0.0.1: this machine only; reach it from another "
        "through an SSH tunnel)",
    )
    p.add_argument("--port", type=port, default=8000, help="TCP port (default 8000)")
    p.add_argument(
        "--token", default=None, help="what every request must carry (default: a fresh one)"
    )
    p.add_argument(
        "--mode",
        choices=MODES,
        default="semi-autonomous",
        help="mode of the first decision (default semi-autonomous; the operator may switch)",
    )
    p.add_argument("--seed", type=seed, default=0, help="the episode's seed (default 0)")
    p.add_argument("--objects", nargs="+", metavar="FILE", default=[], help="OBJ/STL/URDF")
    p.add_argument("--n-objects", type=int, default=6, help="objects in the box (default 6)")
    p.add_argument("--object-set", choices=("full", "paper"), default="full")
    p.add_argument("--policy", default="clearance", help="the autonomous mode's policy")
    p.add_argument(
        "--speed",
        type=speed,
        default=1.0,
        help="the simulated cell's pace, simulated seconds per second (default 1: real time, "
        "as the robot would move; 0: as fast as this machine can)",
    )
    p.add_argument(
        "--mobile",
        action="store_true",
        help="beyond the paper: the platform drives to other stances when no grasp is "
        "executable from where it stands (the view shows it move)",
    )
    p.add_argument(
        "--voxel",
        type=voxel,
        default=0.01,
        help="downsampling grid of the clouds sent, m (default 0.01)",
    )
    p.add_argument(
        "--origin",
        action="append",
        default=[],
        metavar="URL",
        help="another origin the page may be served from, e.g. https://robot.example.org "
        "(a reverse proxy that terminates TLS); repeatable",
    )
    p.add_argument(
        "--web-modules",
        metavar="DIR",
        default=None,
        help="the node_modules folder of the page's npm packages (default: web/node_modules "
        "of the source tree, which make install fills; for an installed wheel, run npm ci on "
        "its web/package-lock.json and name the folder here)",
    )
    p.add_argument("--out", metavar="RESULT.json", default=None, help="write the episode result")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        from affordgrasp.console import ConsoleOperator, ConsoleServer
    except ImportError as e:
        raise InputError(
            f"the console needs the console extra ({e.name} is missing): make install"
        ) from None
    if args.token is not None and not args.token.strip():
        raise InputError("--token must not be empty; leave it out to have one generated")
    operator = ConsoleOperator(mode=args.mode)
    server = ConsoleServer(
        operator,
        host=args.host,
        port=args.port,
        token=args.token,
        voxel=args.voxel,
        allow_origins=args.origin,
        web_modules=None if args.web_modules is None else Path(args.web_modules),
    )
    if args.host not in LOOPBACK:
        print(
            f"console: listening on {args.host}, not only this machine: whoever reaches it with "
            "the token commands the robot (prefer --host 127.0.0.1 and an SSH tunnel)",
            file=sys.stderr,
        )
    server.start()
    missing = sorted({spec for _, spec in server.modules.missing})
    if missing:
        print(
            f"console: the page cannot load {', '.join(missing)} from {server.web_modules}: "
            "run make install (npm ci --prefix web) or name the folder with --web-modules",
            file=sys.stderr,
        )
    print(f"console: open {server.url}", flush=True)
    try:
        if args.sim:
            _episode(args, operator, server)
        print("console: serving until Ctrl-C", flush=True)
        threading.Event().wait()
    finally:
        server.stop()
    return 0


def episode_config(args: argparse.Namespace) -> Any:
    """The episode's ``EpisodeConfig`` from the command's arguments."""
    from affordgrasp.experiments import EpisodeConfig

    return EpisodeConfig(n_objects=args.n_objects, object_set=args.object_set, mobile=args.mobile)


def on_robot(args: argparse.Namespace, operator: Any, robot: Any) -> None:
    """The simulated robot, once built: the console watches its joint states, and its time
    is paced to ``--speed`` times the wall clock's (none with 0)."""
    from affordgrasp.sim.pace import Pacer

    operator.watch(robot)
    if args.speed > 0:
        robot.add_tick_callback(Pacer(args.speed))


def _episode(args: argparse.Namespace, operator: object, server: object) -> None:
    """One episode in the simulated cell with the console as its operator; the clouds sent
    are cropped to the cell's two boxes, and the robot's joint states are watched for the
    page's model of it."""
    from affordgrasp.commands.extract import write_json_atomic
    from affordgrasp.console import ConsoleOperator, ConsoleServer, CropRegion
    from affordgrasp.experiments import run_episode

    assert isinstance(operator, ConsoleOperator) and isinstance(server, ConsoleServer)

    def factory(cell: Any, seed: int) -> ConsoleOperator:
        server.crop_to(CropRegion((cell.source_box, cell.target_box)))
        return operator

    result = run_episode(
        seed=args.seed,
        mode=args.mode,
        policy=args.policy,
        operator=factory,
        objects=args.objects,
        config=episode_config(args),
        on_robot=lambda robot: on_robot(args, operator, robot),
    )
    summary = (
        f"cleared {result.objects_cleared}/{result.objects_total} objects with "
        f"{result.grasp_executions} grasp executions, {result.successful_grasps} successful"
        + (f"; canceled: {result.canceled}" if result.canceled else "")
    )
    operator.finished(summary)
    print(f"console: episode over: {summary}", flush=True)
    if args.out:
        write_json_atomic(args.out, result.to_dict())
        print(f"result -> {args.out}", flush=True)
