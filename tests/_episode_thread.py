"""A one-bar episode of ``run_episode`` on a thread of its own, for the tests of operators that
answer from another thread (the console's websocket and page tests)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any


def episode_on_thread(
    operator: Callable[[Any, int], Any],
    bar: str,
    *,
    mode: str = "semi-autonomous",
    on_robot: Callable[[Any], None] | None = None,
) -> tuple[threading.Thread, list[Any]]:
    """Start one episode (seed 3, the bar alone in the box) with the operator the factory
    ``operator(cell, seed)`` gives (``on_robot`` is handed the robot, as ``run_episode``
    does); the list gets its result, or what it raised."""
    from affordgrasp.experiments import EpisodeConfig, run_episode

    out: list[Any] = []

    def run() -> None:
        try:
            out.append(
                run_episode(
                    seed=3,
                    mode=mode,
                    objects=[bar],
                    operator=operator,
                    config=EpisodeConfig(n_objects=1),
                    on_robot=on_robot,
                )
            )
        except BaseException as e:  # the test reports it
            out.append(e)

    t = threading.Thread(target=run, daemon=True, name="episode")
    t.start()
    return t, out
