"""The browser console as the robot loop's operator.

The robot loop runs on a thread of its own and calls the :class:`ConsoleOperator` as it would
any ``affordgrasp.loop.Operator``: ``decide`` publishes the offer to the connected pages and
blocks until one of them decides; ``should_abort``, polled every control tick, reads a flag an
abort message sets; ``notify`` publishes each log event. The server's websocket handlers hand
the pages' commands to :meth:`ConsoleOperator.submit`, which never blocks: it either passes the
command to the loop or refuses it with why.

A robot given to :meth:`ConsoleOperator.watch` is sampled on the loop's thread
(``_robot_state``) whenever the loop calls the operator, and after each control tick of a
robot that calls back then (the simulated one): its joints and platform pose reach the pages'
model of it as ``RobotMessage``.

Exactly one decision is taken per question the loop asks. Whoever answers first decides; a
second page's choice, line or clear, while that decision is carried out or an execution runs,
is refused, so the robot never moves twice for one question.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

from affordgrasp.console._messages import (
    AbortMessage,
    AffordanceRecord,
    BoxRecord,
    ChooseMessage,
    ClearMessage,
    ClientMessage,
    HelloMessage,
    ImageInfo,
    LineMessage,
    LinkInfo,
    LogEntry,
    LogMessage,
    ModeMessage,
    OfferMessage,
    Phase,
    PullRecord,
    RefusedMessage,
    ServerMessage,
    StateMessage,
    StopMessage,
)
from affordgrasp.console._robot_state import RobotStateSampler, TickingRobot
from affordgrasp.loop import (
    Choose,
    Clear,
    Decision,
    DrawLine,
    LoopEvent,
    Mode,
    Offer,
    Stop,
    SwitchMode,
)
from affordgrasp.robot import Robot

# Where a message goes: a client's name, or None for every client.
Sink = Callable[[ServerMessage, str | None], None]

SHUT_DOWN = "the console shut down"


def affordance_records(offer: Offer) -> list[AffordanceRecord]:
    """The offer's affordances as the small records the page draws."""
    out = []
    for a in offer.affordances:
        labels = a.labels
        green = None if labels is None else bool(labels.feasible and labels.arm is not None)
        x, y, z = (float(v) for v in a.position)
        w, qx, qy, qz = (float(v) for v in a.T_robot_grasp.wxyz)
        out.append(
            AffordanceRecord(
                id=a.id,
                position=(x, y, z),
                quaternion=(w, qx, qy, qz),
                width=float(a.width),
                green=green,
                arm=None if labels is None else labels.arm,
                reason=None if labels is None or green else (labels.reason or "not reachable"),
            )
        )
    return out


def offer_message(offer: Offer, *, awaiting: bool) -> OfferMessage:
    """What the page is told of one look: its affordances and pulls, its image."""
    k, frame = offer.frame.intrinsics, offer.frame
    pose = tuple(float(v) for v in frame.T_robot_camera.wxyz_xyz)
    pulls = [
        PullRecord(
            id=p.id,
            contact=(float(p.pull.contact[0]), float(p.pull.contact[1]), float(p.pull.contact[2])),
            direction=(
                float(p.pull.direction[0]),
                float(p.pull.direction[1]),
                float(p.pull.direction[2]),
            ),
            distance=float(p.pull.distance),
            arm=p.arm,
            tool=p.pull.tool,
        )
        for p in offer.pulls
    ]
    return OfferMessage(
        look=offer.look,
        mode=offer.mode,
        awaiting=awaiting,
        affordances=affordance_records(offer),
        pulls=pulls,
        chosen=None if offer.chosen is None else offer.chosen.id,
        image=ImageInfo(
            width=k.width,
            height=k.height,
            fx=k.fx,
            fy=k.fy,
            cx=k.cx,
            cy=k.cy,
            T_robot_camera=pose,  # type: ignore[arg-type]
            url=None if frame.rgb is None else f"/image/{offer.look}.png",
        ),
        box=BoxRecord(
            center=offer.scene.box.center, size=offer.scene.box.size, yaw=offer.scene.box.yaw
        ),
        wall=time.time(),
    )


class ConsoleOperator:
    """The connected pages, together, as one operator of the robot loop.

    Args:
        mode: The mode the loop starts in (shown until its first event says otherwise).
        log_size: How many log entries a page that (re)connects is sent.

    Attributes:
        offer: The latest look's offer, or None before the first.
    """

    def __init__(self, *, mode: Mode = "semi-autonomous", log_size: int = 500) -> None:
        self._cv = threading.Condition()
        self._sink: Sink = lambda message, to: None
        self.offer: Offer | None = None
        self._offer_message: OfferMessage | None = None
        self._mode: Mode = mode
        self._phase: Phase = "starting"
        self._execution_phase: str | None = None
        self._awaiting = False  # decide() waits for an answer to self.offer
        self._decision: Decision | None = None
        self._decided_by: str | None = None  # who answered the last question
        self._taken: str | None = None  # the last answer, until the loop asks again
        self._control: SwitchMode | Stop | None = None  # for the next decision
        self._abort = False
        self._closed = False
        self._clients = 0
        self._log: deque[LogEntry] = deque(maxlen=log_size)
        self._robot: RobotStateSampler | None = None
        self._robot_ticks = False  # the watched robot calls back after each tick (sampled then)

    def __repr__(self) -> str:
        return f"ConsoleOperator(mode={self._mode!r}, phase={self._phase!r})"

    # --- the server's side ----------------------------------------------------------------

    def attach(self, sink: Sink) -> None:
        """Send every message from now on to ``sink`` (the server; it must not block)."""
        with self._cv:
            self._sink = sink

    def set_clients(self, n: int) -> None:
        """The number of pages connected (shown in the state's link)."""
        with self._cv:
            self._clients = n
            self._publish_state()

    def snapshot(self) -> list[ServerMessage]:
        """What a page that (re)connects is sent: hello, the state, the robot's latest
        state, the current offer, the log so far."""
        with self._cv:
            out: list[ServerMessage] = [HelloMessage(), self._state()]
            if self._robot is not None and self._robot.latest is not None:
                out.append(self._robot.latest)
            if self._offer_message is not None:
                out.append(self._offer_message)
            out.append(LogMessage(entries=list(self._log), replay=True))
            return out

    def state(self) -> StateMessage:
        """The state now: mode, phase, link (the server's heartbeat sends it)."""
        with self._cv:
            return self._state()

    def close(self) -> None:
        """The console shuts down: a waiting decision becomes Stop, an execution aborts."""
        with self._cv:
            self._closed = True
            self._cv.notify_all()

    def finished(self, detail: str) -> None:
        """The episode is over (``detail`` says how); nothing more will be asked."""
        with self._cv:
            self._phase, self._execution_phase = "finished", None
            self._append(LoopEvent(0.0, "finished", self._mode, detail, time.time()), t=None)
            self._publish_state()

    def submit(self, message: ClientMessage, client: str) -> RefusedMessage | None:
        """Pass one page's command to the loop, or say why not (None: taken). Never blocks."""
        with self._cv:
            if self._closed:
                return self._refuse(message, "the console is shutting down")
            if isinstance(message, AbortMessage):
                if not self._executing:
                    return self._refuse(message, "nothing to abort: no execution is under way")
                self._abort = True
                return None
            if isinstance(message, ModeMessage | StopMessage):
                control = (
                    SwitchMode(message.mode)
                    if isinstance(message, ModeMessage)
                    else Stop(f"the operator stopped ({client})")
                )
                if self._control is not None:
                    return self._refuse(
                        message,
                        f"{_describe(self._control)} is already pending; it applies at the "
                        "next decision",
                    )
                if self._awaiting and self._decision is None:
                    self._answer(control, client)
                else:
                    self._control = control  # at the next decide() or interrupt()
                    self._publish_state()  # the pages see it pending
                return None
            return self._decide(message, client)

    # --- the robot loop's side: the robot's state ----------------------------------------

    def watch(self, robot: Robot, *, interval_s: float = 0.1, tolerance: float = 1e-3) -> None:
        """Sample ``robot``'s state for the pages from now on (see ``RobotStateSampler`` for
        ``interval_s`` and ``tolerance``): at every call of the loop and, for a robot that
        calls back after each control tick, then too. Call it on the loop's thread."""
        sampler = RobotStateSampler(robot, interval_s=interval_s, tolerance=tolerance)
        self._robot = sampler  # it holds the robot weakly: the loop owns it

        def after_tick(_: object) -> None:
            if self._robot is sampler:  # not once another robot is watched
                self.tick()

        self._robot_ticks = isinstance(robot, TickingRobot)
        if isinstance(robot, TickingRobot):
            robot.add_tick_callback(after_tick)
        self.tick(force=True)

    def tick(self, *, force: bool = False) -> None:
        """Sample the watched robot (if any) and send its state if it moved; on the loop's
        thread. Readings are at most ``interval_s`` apart unless ``force``d."""
        if self._robot is None:
            return
        message = self._robot.sample(force=force)
        if message is not None:
            with self._cv:
                self._sink(message, None)

    # --- the robot loop's side: the Operator protocol -------------------------------------

    def decide(self, offer: Offer) -> Decision:
        self.tick(force=True)  # the pose the robot waits in
        with self._cv:
            if self._closed:
                return Stop(SHUT_DOWN)
            self._taken = None
            if self._control is not None:
                control, self._control = self._control, None
                self._show(offer, awaiting=False)
                self._publish_state()
                return control
            self._show(offer, awaiting=True)
            self._awaiting, self._decision = True, None
            self._phase = "deciding"
            self._publish_state()
            while self._decision is None and not self._closed:
                self._cv.wait()
            decision = self._decision if self._decision is not None else Stop(SHUT_DOWN)
            self._awaiting, self._decision = False, None
            self._taken = _describe(decision)
            if self._offer_message is not None:
                self._show(offer, awaiting=False)
            return decision

    def interrupt(self, offer: Offer) -> SwitchMode | Stop | None:
        self.tick(force=True)
        with self._cv:
            if self._closed:
                return Stop(SHUT_DOWN)
            if offer is not self.offer:
                self._show(offer, awaiting=False)
            control, self._control = self._control, None
            if control is not None:
                self._publish_state()
            return control

    def should_abort(self) -> bool:
        if not self._robot_ticks:  # polled every control tick of an execution
            self.tick()
        with self._cv:
            return self._abort or self._closed

    def notify(self, event: LoopEvent) -> None:
        self.tick(force=True)
        with self._cv:
            self._mode = event.mode
            if event.kind == "phase":  # not kept in the log: the state says it
                self._phase, self._execution_phase = "executing", event.detail
                self._publish_state()
                return
            if event.kind in ("choose", "line"):
                self._phase, self._execution_phase = "executing", None
            elif event.kind in ("execution", "pull"):
                self._phase, self._execution_phase = "looking", None
                self._abort, self._taken = False, None
            elif event.kind == "look":
                self._phase = "looking"
            elif event.kind == "refused":
                self._taken = None
                if self._decided_by is not None:
                    self._sink(RefusedMessage(reason=event.detail), self._decided_by)
            elif event.kind == "stop":
                self._phase = "finished"
            self._append(event, t=event.t)
            self._publish_state()

    # --- inside the lock ------------------------------------------------------------------

    @property
    def _executing(self) -> bool:
        return self._phase == "executing"

    def _refuse(self, message: ClientMessage, reason: str) -> RefusedMessage:
        return RefusedMessage(reason=reason, of=message.type)

    def _answer(self, decision: Decision, client: str) -> None:
        self._decision, self._decided_by = decision, client
        self._cv.notify_all()

    def _decide(
        self, message: ChooseMessage | ClearMessage | LineMessage, client: str
    ) -> RefusedMessage | None:
        """A choice, line or clear: the answer to the loop's question, if it asks one."""
        if self._executing:
            what = self._execution_phase or "starting"
            return self._refuse(
                message, f"an execution is running ({what}): wait for it to end, or abort it"
            )
        if not self._awaiting or self._decision is not None:
            taken = _describe(self._decision) if self._decision is not None else self._taken
            if taken is not None:
                by = f" by {self._decided_by}" if self._decided_by else ""
                return self._refuse(
                    message, f"a decision was already taken{by} ({taken}); wait for the next offer"
                )
            why = (
                "the policy decides in the autonomous mode"
                if self._mode == "autonomous"
                else (f"it is {self._phase}")
            )
            return self._refuse(message, f"the robot is not waiting for a decision: {why}")
        offer = self.offer
        assert offer is not None
        if isinstance(message, ClearMessage):
            self._answer(Clear(), client)
            return None
        if isinstance(message, LineMessage):
            if message.look is not None and message.look != offer.look:
                return self._refuse(
                    message,
                    f"the line was drawn on the image of look {message.look}; the current look "
                    f"is {offer.look}: draw it again",
                )
            self._answer(DrawLine.of(message.uv), client)
            return None
        ids = [a.id for a in offer.affordances] + [p.id for p in offer.pulls]
        if message.id not in ids:
            shown = f"{min(ids)}-{max(ids)}" if ids else "none"
            return self._refuse(
                message,
                f"no affordance has id {message.id} in look {offer.look} (its ids: {shown}); "
                "an id of an earlier look is stale",
            )
        self._answer(Choose(message.id), client)
        return None

    def _show(self, offer: Offer, *, awaiting: bool) -> None:
        self.offer = offer
        self._mode = offer.mode
        self._offer_message = offer_message(offer, awaiting=awaiting)
        self._sink(self._offer_message, None)

    def _append(self, event: LoopEvent, *, t: float | None) -> None:
        entry = LogEntry(
            t=round(event.t if t is None else t, 3),
            kind=event.kind,
            mode=event.mode,
            detail=event.detail,
            wall=event.wall,
            outcome=event.outcome,
        )
        self._log.append(entry)
        self._sink(LogMessage(entries=[entry]), None)

    def _state(self) -> StateMessage:
        return StateMessage(
            mode=self._mode,
            phase=self._phase,
            execution_phase=self._execution_phase,
            pending=None if self._control is None else _describe(self._control),
            link=LinkInfo(clients=self._clients, wall=time.time()),
        )

    def _publish_state(self) -> None:
        self._sink(self._state(), None)


def _describe(d: Decision) -> str:
    """A decision in a few words, for refusals."""
    if isinstance(d, Choose):
        return f"affordance {d.id}"
    if isinstance(d, DrawLine):
        return "a line on the image"
    if isinstance(d, Clear):
        return "clear"
    if isinstance(d, SwitchMode):
        return f"a switch to {d.mode}"
    return "stop"
