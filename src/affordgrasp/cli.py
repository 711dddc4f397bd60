"""The ``affordgrasp`` command. Each subcommand lives in its own module under ``commands/``."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from affordgrasp.commands._args import Parser
from affordgrasp.errors import AffordgraspError

# Modules that define ``register(subparsers)``; each adds one subcommand.
COMMAND_MODULES = [
    "affordgrasp.commands.console",
    "affordgrasp.commands.extract",
    "affordgrasp.commands.run",
    "affordgrasp.commands.scene",
]


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="affordgrasp",
        description="Affordance-based grasping of unknown objects from cluttered boxes.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.func(args)
    except AffordgraspError as e:
        print(f"affordgrasp {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"affordgrasp {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
