"""Argument types and the parser class the ``affordgrasp`` commands share."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import NoReturn, TypeVar

T = TypeVar("T", int, float)


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``prog: error: ...``), not usage and a
    message: a user who mistyped one value is told which, and ``--help`` shows the rest."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def bounded(
    cast: Callable[[str], T], ok: Callable[[T], bool], what: str, *, read_as: str | None = None
) -> Callable[[str], T]:
    """An argument type: the text read by ``cast`` (``read_as`` says what it must read as,
    default ``what``) and accepted when ``ok``; refused with what it ``must be``."""

    def parse(text: str) -> T:
        try:
            value = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {read_as or what}, got {text!r}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"must be {what}, got {value}")
        return value

    return parse


# A seed: a non-negative integer (NumPy's generators take no other).
seed = bounded(int, lambda v: v >= 0, "a non-negative integer")
