"""One exception hierarchy for affordgrasp.

Every message says what was wrong and, where it can, what to do about it.
"""

from __future__ import annotations


class AffordgraspError(Exception):
    """Base class of every error affordgrasp raises on purpose."""


class InputError(AffordgraspError, ValueError):
    """An input (file, array, argument) is malformed or inconsistent."""


class PointCloudFileError(InputError):
    """A point-cloud or image file cannot be read; the message names the file and the problem."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class SceneFileError(InputError):
    """A scene description (scene.json) is missing a field or has a malformed one."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class EmptyCloudError(InputError):
    """A point cloud holds no valid (finite, non-zero depth) point."""


class BoxEmptyError(AffordgraspError):
    """No points remain inside the box volume after cropping.

    Usually the box pose or ``world_from_camera`` is wrong, or the box is really empty.
    """
