"""Subcommands of the ``affordgrasp`` CLI; each module defines ``register(subparsers)``."""
