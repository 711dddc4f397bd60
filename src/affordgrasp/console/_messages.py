"""Every message between the console's page and its server, each defined once.

Messages travel as JSON text over the websocket, one object per message, told apart by its
``type`` field. The page sends the :data:`ClientMessage` kinds (the operator's commands) and the
server sends the :data:`ServerMessage` kinds (what the robot offers, does and says). Both sides
validate against the same models: the server with pydantic, the page with the JSON schema that
:func:`message_schema` gives (served at ``/schema.json``). Poses are in the robot frame, metres,
quaternions ``wxyz`` as everywhere in affordgrasp.
"""

from __future__ import annotations

import json
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from affordgrasp.errors import InputError

PROTOCOL = 3  # bumped whenever a message changes shape (3: the robot message)

ModeName = Literal["manual", "semi-autonomous", "autonomous"]
Vec3 = tuple[float, float, float]


class _Message(BaseModel):
    """A message: frozen, and nothing beyond its fields (a misspelt field is an error, not
    silently dropped)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


# --- client -> server: the operator's commands -------------------------------------------


class ChooseMessage(_Message):
    """Execute the offered affordance (or pull) with this id (semi-autonomous mode)."""

    type: Literal["choose"]
    id: Annotated[int, Field(strict=True, ge=0)]


class ClearMessage(_Message):
    """Forget the offered affordances and wait for fresh ones."""

    type: Literal["clear"]


class LineMessage(_Message):
    """A line drawn on the camera image of look ``look`` (manual mode): (u, v) pixels, two
    points or more; ``look`` may be left out, then the line is taken as drawn on the current
    image."""

    type: Literal["line"]
    uv: Annotated[list[tuple[float, float]], Field(min_length=2, max_length=256)]
    look: Annotated[int, Field(ge=0)] | None = None


class ModeMessage(_Message):
    """Switch the operational mode from the next decision on."""

    type: Literal["mode"]
    mode: ModeName


class AbortMessage(_Message):
    """Abort the execution under way: the hand opens and the arm goes home."""

    type: Literal["abort"]


class StopMessage(_Message):
    """End the episode at the next decision."""

    type: Literal["stop"]


ClientMessage = Annotated[
    ChooseMessage | ClearMessage | LineMessage | ModeMessage | AbortMessage | StopMessage,
    Field(discriminator="type"),
]


# --- server -> client: what the robot offers, does and says ------------------------------


class HelloMessage(_Message):
    """The first message on every connection."""

    type: Literal["hello"] = "hello"
    protocol: int = PROTOCOL
    modes: tuple[ModeName, ...] = ("manual", "semi-autonomous", "autonomous")


class AffordanceRecord(_Message):
    """One grasp affordance as the page draws it: a hand at ``position`` (the grasp centre, m)
    turned by ``quaternion`` (wxyz; approach along its z axis, closing along x), opened to
    ``width`` (m). ``green`` is None when it is not labelled (manual mode, or beyond the
    autonomous policy's order); ``reason`` says why a red one is red."""

    id: int
    position: Vec3
    quaternion: tuple[float, float, float, float]
    width: float
    green: bool | None
    arm: str | None
    reason: str | None


class PullRecord(_Message):
    """A pull the robot offers (beyond the paper): press at ``contact`` (m) and drag the
    object ``distance`` (m) along ``direction`` away from a wall, with ``arm``'s ``tool``."""

    id: int
    contact: Vec3
    direction: Vec3
    distance: float
    arm: str
    tool: str


class ImageInfo(_Message):
    """The look's camera image: its size and pinhole intrinsics (pixels) and the camera's pose
    in the robot frame (``T_robot_camera``, wxyz_xyz), so that a line can be drawn on it and
    the hands projected onto it. ``url`` fetches it as PNG (the token is needed as for any
    request); None when the camera gave no colour."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    T_robot_camera: tuple[float, float, float, float, float, float, float]
    url: str | None


class BoxRecord(_Message):
    """The known box (its inner volume): ``center`` (m, robot frame), ``size`` along its own
    x, y, z (m) and ``yaw`` about the robot's z (rad), as ``affordgrasp.geometry.BoxSpec``."""

    center: Vec3
    size: Vec3
    yaw: float


class OfferMessage(_Message):
    """A look and what it offers. ``awaiting`` is true when the robot waits for the
    operator's decision on it (manual and semi-autonomous modes); in the autonomous mode the
    policy decides and ``chosen`` is its choice. ``box`` is the source box the robot knows
    (the page outlines it, and a VR session stands the operator beside it)."""

    type: Literal["offer"] = "offer"
    look: int
    mode: ModeName
    awaiting: bool
    affordances: list[AffordanceRecord]
    pulls: list[PullRecord]
    chosen: int | None
    image: ImageInfo
    box: BoxRecord
    wall: float


Phase = Literal["starting", "looking", "deciding", "executing", "finished"]


class LinkInfo(_Message):
    """The link as the server sees it: the clients connected and the server's clock (``wall``,
    ``time.time()``, s), from which the page tells the age of what it shows."""

    clients: int
    wall: float


class StateMessage(_Message):
    """The robot's state: the mode, what it does now (``phase``; during an execution,
    ``execution_phase`` names the executor's phase), a mode switch or stop the operator asked
    for that waits for the next decision (``pending``, in words), and the link."""

    type: Literal["state"] = "state"
    mode: ModeName
    phase: Phase
    execution_phase: str | None
    pending: str | None = None
    link: LinkInfo


class LogEntry(_Message):
    """One entry of the operator's log (``affordgrasp.loop.LoopEvent``): robot time ``t`` (s),
    ``kind`` ("choose", "line", "execution", "refused", ...), in words ``detail``; an
    execution's or pull's ``outcome`` ("placed", "failed", "aborted") when it is one."""

    t: float
    kind: str
    mode: ModeName
    detail: str
    wall: float
    outcome: str | None = None


class LogMessage(_Message):
    """New log entries, oldest first. ``replay`` is true for the log so far, sent on
    (re)connecting: it replaces what the page listed, and says nothing new happened."""

    type: Literal["log"] = "log"
    entries: list[LogEntry]
    replay: bool = False


class RefusedMessage(_Message):
    """A command that was not carried out, and why; nothing moved. ``of`` is the refused
    command's type when it could be read."""

    type: Literal["refused"] = "refused"
    reason: str
    of: str | None = None


class CloudMessage(_Message):
    """Announces the binary websocket message that follows: the look's point cloud,
    downsampled and quantised (``affordgrasp.console._stream``), ``points`` long, robot
    frame. Sent only when the cloud changed."""

    type: Literal["cloud"] = "cloud"
    look: int
    points: int
    voxel: float
    bytes: int
    encoding: Literal["int16-mm-xyz+uint8-rgb"] = "int16-mm-xyz+uint8-rgb"


class RobotMessage(_Message):
    """The robot's measured state, as its encoders and odometry give it (``Robot``): the
    platform's pose in the odometry (robot) frame, ``base`` = (x, y, yaw) in m, m, rad; each
    body joint's position by the URDF's joint name (``affordgrasp.robot.BODY_JOINTS``: the
    torso in m, the head and arms in rad), for the view's model of the robot
    (``/robot/armar6.urdf``); robot time ``t``, s. Sent when something moved by more than
    about a millimetre or milliradian, at most about ten times a second."""

    type: Literal["robot"] = "robot"
    t: float
    base: Vec3
    joints: dict[str, float]


ServerMessage = Annotated[
    HelloMessage
    | OfferMessage
    | StateMessage
    | LogMessage
    | RefusedMessage
    | CloudMessage
    | RobotMessage,
    Field(discriminator="type"),
]

CLIENT_TYPES = ("choose", "clear", "line", "mode", "abort", "stop")
_client = TypeAdapter[ClientMessage](ClientMessage)
_server = TypeAdapter[ServerMessage](ServerMessage)


class MessageError(InputError):
    """A message that is not one the console knows; ``str()`` says what was wrong, ``of`` is
    the message's ``type`` when it had one."""

    def __init__(self, reason: str, of: str | None = None) -> None:
        super().__init__(reason)
        self.of = of


def _summary(e: ValidationError) -> str:
    """Pydantic's errors in one line each: where in the message, and what was wrong."""
    parts = []
    for err in e.errors(include_url=False)[:5]:
        where = ".".join(str(p) for p in err["loc"])
        parts.append(f"{where}: {err['msg']}" if where else err["msg"])
    more = len(e.errors()) - len(parts)
    return "; ".join(parts) + (f" (and {more} more)" if more > 0 else "")


def parse_client(text: str | bytes) -> ClientMessage:
    """The command in one websocket text message, or ``MessageError`` naming what is wrong
    (not JSON, no or unknown ``type``, a missing, misspelt or mistyped field)."""
    try:
        data = json.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise MessageError(f"not JSON: {e}") from None
    if not isinstance(data, dict):
        raise MessageError(f"a message is a JSON object with a 'type', got {type(data).__name__}")
    if "type" not in data:
        raise MessageError(f"a message needs a 'type', one of {', '.join(CLIENT_TYPES)}")
    try:
        return _client.validate_python(data)
    except ValidationError as e:
        kind = data["type"] if isinstance(data["type"], str) else None
        raise MessageError(f"bad {data['type']!r} message: {_summary(e)}", kind) from None


def parse_server(text: str | bytes) -> ServerMessage:
    """A server message read back (the tests and any Python client), validated."""
    try:
        return _server.validate_json(text)
    except ValidationError as e:
        raise MessageError(f"bad server message: {_summary(e)}") from None


def dump(message: BaseModel) -> str:
    """A message as the JSON text sent over the websocket."""
    return message.model_dump_json()


def message_schema() -> dict[str, object]:
    """The JSON schema of every message: ``client`` (what the page may send) and ``server``
    (what it receives), for the page to validate against."""
    return {
        "protocol": PROTOCOL,
        "client": _client.json_schema(),
        "server": _server.json_schema(),
    }
