"""The operator console: the robot loop's operator in a browser, over a websocket.

``ConsoleOperator`` is the loop's operator, ``ConsoleServer`` the web server the pages connect
to, and ``_messages`` every message between them, defined once with its JSON schema. The page
draws the robot from ``_robot_model``'s URDF, posed by the joint states ``_robot_state``
samples from the ``Robot`` protocol (``ConsoleOperator.watch``). Needs the
``console`` extra (starlette, uvicorn, pydantic, websockets).
"""

from affordgrasp.console._messages import (
    ClientMessage,
    MessageError,
    ServerMessage,
    message_schema,
    parse_client,
    parse_server,
)
from affordgrasp.console._operator import ConsoleOperator
from affordgrasp.console._server import ConsoleServer
from affordgrasp.console._stream import CloudStream, CropRegion, decode_cloud, encode_cloud

__all__ = [
    "ClientMessage",
    "CloudStream",
    "ConsoleOperator",
    "ConsoleServer",
    "CropRegion",
    "MessageError",
    "ServerMessage",
    "decode_cloud",
    "encode_cloud",
    "message_schema",
    "parse_client",
    "parse_server",
]
