"""A person at a terminal as the robot loop's operator (``affordgrasp run --operator terminal``).

Each look is shown as a table of its affordances (id, position, width, green or red, arm) and a
picture written to a file (the camera image with the hands drawn on it, and the top view). The
operator types, one command a line:

- an id: execute that affordance (semi-autonomous mode), or make the pull offered with it (an
  object dragged away from a wall; manual and semi-autonomous modes);
- ``u1 v1 u2 v2``: a line on the camera image, pixels (manual mode);
- ``c``: clear the affordances and wait for fresh ones;
- ``m MODE``: switch to ``manual``, ``semi-autonomous`` or ``autonomous``;
- ``a``: abort the execution under way (the hand opens, the arm goes home);
- ``s``: stop the episode.

Lines are read on a thread of their own, so an ``a`` typed while the arm moves is seen at the
next control tick, and ``m``/``s`` typed during the autonomous mode at its next decision.
"""

from __future__ import annotations

import queue
import sys
import threading
from pathlib import Path
from typing import TextIO

from affordgrasp.loop import (
    MODES,
    Choose,
    Clear,
    Decision,
    DrawLine,
    LoopEvent,
    Offer,
    Stop,
    SwitchMode,
)
from affordgrasp.selection import is_executable

HELP = (
    "commands: an id to execute it (semi-autonomous), 'u1 v1 u2 v2' to draw a line (manual), "
    f"'c' to clear, 'm MODE' to switch ({', '.join(MODES)}), 'a' to abort, 's' to stop"
)
_EOF = object()


class TerminalOperator:
    """The operator's side of a terminal: commands in on ``inp``, tables and events out on
    ``out``, a picture of each look in ``pictures``."""

    def __init__(
        self, inp: TextIO | None = None, out: TextIO | None = None, pictures: Path | None = None
    ) -> None:
        self.inp = inp if inp is not None else sys.stdin
        self.out = out if out is not None else sys.stdout
        self.pictures = Path(pictures) if pictures is not None else Path("looks")
        self._lines: queue.Queue[object] = queue.Queue()
        self._pending: list[str] = []  # commands typed during an execution, for later
        self._closed = False
        self._shown = -1  # the look shown last
        threading.Thread(target=self._read, daemon=True, name="terminal-operator").start()

    def _read(self) -> None:
        for line in self.inp:
            self._lines.put(line.strip())
        self._lines.put(_EOF)

    def _say(self, text: str) -> None:
        print(text, file=self.out, flush=True)

    def _take(self, *, block: bool) -> str | None:
        """The next line typed (blocking or not): None for none yet, ``"\\x04"`` at the end."""
        if self._closed:
            return "\x04"
        try:
            item = self._lines.get(block=block)
        except queue.Empty:
            return None
        if item is _EOF:
            self._closed = True
            return "\x04"
        assert isinstance(item, str)
        return item

    def _next(self, *, block: bool) -> str | None:
        """A command kept from an execution first, else the next line typed."""
        if self._pending:
            return self._pending.pop(0)
        return self._take(block=block)

    # --- showing a look -------------------------------------------------------------------

    def _show(self, offer: Offer) -> None:
        from affordgrasp.viz import affordance_picture, save_picture

        seg = offer.segmentation
        path = self.pictures / f"look-{offer.look:03d}.png"
        save_picture(
            affordance_picture(
                list(offer.affordances),
                offer.scene,
                image=offer.frame.rgb,
                points_robot=None if seg is None else seg.cloud.points,
                labels=None if seg is None else seg.labels,
            ),
            path,
        )
        k = offer.frame.intrinsics
        self._say(f"look {offer.look} ({offer.mode}): {len(offer.affordances)} affordances; "
                  f"picture -> {path} (camera image {k.width} x {k.height} px)")  # fmt: skip
        if offer.mode != "manual":
            self._say("   id        x       y       z   width  label  arm")
            for a in sorted(offer.affordances, key=lambda a: -float(a.position[2])):
                x, y, z = a.position
                if a.labels is None:
                    label, arm = "-", "-"
                else:
                    label = "green" if is_executable(a) else "red"
                    arm = a.labels.arm or "-"
                self._say(f"  {a.id:3d}  {x:+.3f}  {y:+.3f}  {z:+.3f}  {a.width * 100:4.1f}cm  "
                          f"{label:5s}  {arm}")  # fmt: skip
        for p in offer.pulls:
            x, y, z = p.pull.contact
            dx, dy, _ = p.pull.direction
            cm = p.pull.distance * 100
            self._say(f"  {p.id:3d}  {x:+.3f}  {y:+.3f}  {z:+.3f}  pull {cm:.0f} cm along "
                      f"({dx:+.2f}, {dy:+.2f}) off a wall with the {p.arm} arm")  # fmt: skip
        self._say(HELP)

    # --- the Operator protocol ------------------------------------------------------------

    def decide(self, offer: Offer) -> Decision:
        if offer.look != self._shown:
            self._show(offer)
            self._shown = offer.look
        while True:
            print("> ", end="", file=self.out, flush=True)
            line = self._next(block=True)
            assert line is not None
            decision = self._parse(line, offer)
            if decision is not None:
                return decision

    def _parse(self, line: str, offer: Offer) -> Decision | None:
        words = line.split()
        if line == "\x04":
            return Stop("the terminal closed")
        if not words:
            return None
        head = words[0].lower()
        if head == "s":
            return Stop("the operator stopped at the terminal")
        if head == "c":
            return Clear()
        if head == "m":
            if len(words) != 2 or words[1] not in MODES:
                self._say(f"'m' needs one of {', '.join(MODES)}")
                return None
            return SwitchMode(words[1])
        if head == "a":
            self._say("nothing to abort: no execution is under way")
            return None
        try:
            numbers = [float(w) for w in words]
        except ValueError:
            self._say(f"not a command: {line!r}; {HELP}")
            return None
        if len(numbers) == 1 and numbers[0].is_integer():
            return Choose(int(numbers[0]))
        if len(numbers) == 4:
            return DrawLine.of([numbers[:2], numbers[2:]])
        self._say(f"give an id or four pixel coordinates 'u1 v1 u2 v2', got {line!r}")
        return None

    def interrupt(self, offer: Offer) -> SwitchMode | Stop | None:
        while (line := self._next(block=False)) is not None:
            decision = self._parse(line, offer) if line.split()[:1] != ["a"] else None
            if isinstance(decision, SwitchMode | Stop):
                return decision
            if decision is not None:
                self._say("the autonomous mode takes only 'm MODE' and 's'")
        return None

    def should_abort(self) -> bool:
        while (line := self._take(block=False)) not in (None, "\x04"):
            assert line is not None
            if line.lower() == "a":
                return True
            self._pending.append(line)  # for the next decision
        return False

    def notify(self, event: LoopEvent) -> None:
        if event.kind in ("refused", "switch", "clear", "stop", "abort", "execution", "pull"):
            self._say(f"[{event.t:7.1f} s] {event.kind}: {event.detail}")
