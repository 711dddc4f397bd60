"""The robot package's one error type, part of affordgrasp's hierarchy."""

from __future__ import annotations

from affordgrasp.errors import AffordgraspError


class RobotModelError(AffordgraspError):
    """The robot or hand model cannot be built; the message names the file and the problem."""
