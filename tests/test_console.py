"""The operator console's server: a real uvicorn server on a free loopback port, real websocket
and HTTP clients, and (marked sim) the simulated cell behind it."""

from __future__ import annotations

import gc
import json
import threading
import time
import urllib.error
import urllib.request
import weakref
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import ClientConnection, connect

from _episode_thread import episode_on_thread
from affordgrasp.affordances import GraspAffordance
from affordgrasp.console import (
    ConsoleOperator,
    ConsoleServer,
    decode_cloud,
    encode_cloud,
    parse_server,
)
from affordgrasp.console._messages import (
    CloudMessage,
    LogMessage,
    OfferMessage,
    RefusedMessage,
    RobotMessage,
    ServerMessage,
    StateMessage,
)
from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.io import CameraIntrinsics, PointCloud, SceneSpec
from affordgrasp.loop import Choose, Decision, Offer, Stop, SwitchMode
from affordgrasp.robot import BODY_JOINTS, CameraFrame, drive_to

TOKEN = "test-token-not-secret"
_direct = urllib.request.build_opener(urllib.request.ProxyHandler({}))  # no proxy for loopback


@pytest.fixture
def server() -> Iterator[ConsoleServer]:
    s = ConsoleServer(ConsoleOperator(), port=0, token=TOKEN)
    s.start()
    yield s
    s.stop()


def _get(s: ConsoleServer, path: str, headers: dict[str, str] | None = None) -> tuple[int, bytes]:
    request = urllib.request.Request(f"http://127.0.0.1:{s.port}{path}", headers=headers or {})
    try:
        with _direct.open(request, timeout=5) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


class Client:
    """A page's websocket, read message by message."""

    def __init__(self, s: ConsoleServer, *, token: str | None = TOKEN, **kw: Any) -> None:
        query = "" if token is None else f"?token={token}"
        self.ws: ClientConnection = connect(
            f"ws://127.0.0.1:{s.port}/ws{query}", proxy=None, max_size=None, **kw
        ).__enter__()  # closed by close(); a context manager per client would nest deep
        self.seen: list[ServerMessage] = []
        self.binary: list[bytes] = []

    def send(self, doc: dict[str, Any] | str) -> None:
        self.ws.send(doc if isinstance(doc, str) else json.dumps(doc))

    def until(self, want: Callable[[ServerMessage], bool], timeout_s: float = 10.0) -> Any:
        """The first message from now on that ``want`` accepts (messages skipped are kept)."""
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            try:
                raw = self.ws.recv(timeout=left)
            except TimeoutError:
                break
            if isinstance(raw, bytes):
                self.binary.append(raw)
                continue
            m = parse_server(raw)
            self.seen.append(m)
            if want(m):
                return m
        raise AssertionError(f"no such message within {timeout_s} s; seen: {self.seen[-5:]}")

    def refusal(self, timeout_s: float = 5.0) -> RefusedMessage:
        m = self.until(lambda m: isinstance(m, RefusedMessage), timeout_s)
        assert isinstance(m, RefusedMessage)
        return m

    def close(self) -> None:
        self.ws.close()


def test_a_quiet_link_still_gets_the_state_with_the_servers_clock(server: ConsoleServer) -> None:
    """With nothing happening, a page is still sent the state every couple of seconds (the
    heartbeat), each with the server's clock later than the last: the page tells a quiet link
    from a dead one and the age of what it shows."""
    c = Client(server)
    c.until(lambda m: isinstance(m, LogMessage))  # the snapshot's last message
    t0 = time.monotonic()
    first = c.until(lambda m: isinstance(m, StateMessage), timeout_s=5)
    second = c.until(lambda m: isinstance(m, StateMessage), timeout_s=5)
    assert time.monotonic() - t0 >= 1.0, "a heartbeat, not a burst"
    assert second.link.wall - first.link.wall >= 1.0
    c.close()


def test_a_client_too_far_behind_gets_what_is_current_instead_of_what_waits() -> None:
    """More messages for a client than its queue holds: what waits is dropped, and the client
    is sent the snapshot a reconnecting page gets (hello, state, log), then goes on."""
    s = ConsoleServer(ConsoleOperator(), port=0, token=TOKEN, queue_size=16)
    s.start()
    try:
        c = Client(s)
        c.until(lambda m: isinstance(m, LogMessage))  # the first snapshot's last message
        burst = [f'{{"type": "refused", "reason": "burst {i}"}}' for i in range(40)]
        assert s._loop is not None
        s._loop.call_soon_threadsafe(s._deliver, burst, None)  # at once, as a stalled link sees
        c.until(lambda m: m.type == "hello", timeout_s=5)
        c.until(lambda m: isinstance(m, LogMessage), timeout_s=5)
        got = [m.reason for m in c.seen if isinstance(m, RefusedMessage)]
        assert len(got) < 16 and "burst 39" not in got, got
        c.send({"type": "abort"})  # the link still works
        assert "nothing to abort" in c.refusal().reason
        c.close()
    finally:
        s.stop()


# --- security -----------------------------------------------------------------------------


def test_http_without_the_right_token_gets_401_and_nothing_else(server: ConsoleServer) -> None:
    """No token, a wrong one or a wrong scheme: 401 with no content; the right one, in the
    query or as a bearer header, gets the schema."""
    for path, headers in [
        ("/schema.json", None),
        ("/schema.json?token=wrong", None),
        ("/schema.json", {"Authorization": "Bearer wrong"}),
        ("/schema.json", {"Authorization": f"Basic {TOKEN}"}),
        ("/", None),
        ("/image/0.png", None),
    ]:
        status, body = _get(server, path, headers)
        assert status == 401, path
        assert b"schema" not in body and b"console" not in body
    status, body = _get(server, f"/schema.json?token={TOKEN}")
    assert status == 200
    schema = json.loads(body)
    assert {"client", "server"} <= set(schema)
    assert "ChooseMessage" in json.dumps(schema["client"])
    status, _ = _get(server, "/schema.json", {"Authorization": f"Bearer {TOKEN}"})
    assert status == 200


def test_websocket_without_the_right_token_is_refused_at_the_handshake(
    server: ConsoleServer,
) -> None:
    """A websocket with no token or a wrong one is refused with 401 before it is accepted; a
    bearer header is as good as the query."""
    for token in (None, "wrong", TOKEN + "x"):
        with pytest.raises(InvalidStatus) as e:
            Client(server, token=token)
        assert e.value.response.status_code == 401
    c = Client(server, token=None, additional_headers={"Authorization": f"Bearer {TOKEN}"})
    assert c.until(lambda m: m.type == "hello")
    c.close()


def test_websocket_from_another_origin_is_refused(server: ConsoleServer) -> None:
    """A page of another site, even with the token, may not open the websocket; the server's
    own origin may."""
    for origin in ("http://evil.example", f"http://127.0.0.1:{server.port + 1}", "null"):
        with pytest.raises(InvalidStatus) as e:
            Client(server, origin=origin)  # type: ignore[arg-type]
        assert e.value.response.status_code == 403
    c = Client(server, origin=f"http://127.0.0.1:{server.port}")  # type: ignore[arg-type]
    assert c.until(lambda m: m.type == "hello")
    c.close()


def test_a_reverse_proxys_origin_is_accepted_only_when_allowed() -> None:
    """Behind a reverse proxy that terminates TLS the page comes from the proxy's origin:
    refused unless the server is told to allow it; a malformed allowed origin is refused at
    once."""
    proxy = "https://robot.example.org"
    s = ConsoleServer(ConsoleOperator(), port=0, token=TOKEN, allow_origins=[proxy])
    s.start()
    try:
        c = Client(s, origin=proxy)  # type: ignore[arg-type]
        assert c.until(lambda m: m.type == "hello")
        c.close()
        with pytest.raises(InvalidStatus) as e:
            Client(s, origin="https://other.example.org")  # type: ignore[arg-type]
        assert e.value.response.status_code == 403
    finally:
        s.stop()
    s = ConsoleServer(ConsoleOperator(), port=0, token=TOKEN)
    s.start()
    try:
        with pytest.raises(InvalidStatus) as e:
            Client(s, origin=proxy)  # type: ignore[arg-type]
        assert e.value.response.status_code == 403
    finally:
        s.stop()
    for bad in ("robot.example.org", "ftp://robot.example.org", "https://robot.example.org/ui"):
        with pytest.raises(InputError, match="allowed origin"):
            ConsoleServer(ConsoleOperator(), port=0, token=TOKEN, allow_origins=[bad])


def test_a_malformed_message_is_refused_by_name_and_the_link_stays_usable(
    server: ConsoleServer,
) -> None:
    """Not JSON, an unknown type, a field of the wrong type, a misspelt field: each refused
    with what was wrong; the same connection then still answers."""
    c = Client(server)
    c.until(lambda m: m.type == "hello")
    c.send("{not json")
    assert "not JSON" in c.refusal().reason
    c.send({"type": "grab", "id": 1})
    r = c.refusal()
    assert "grab" in r.reason and "choose" in r.reason
    c.send({"type": "choose", "id": "three"})
    r = c.refusal()
    assert "id" in r.reason and "integer" in r.reason and r.of == "choose"
    c.send({"type": "line", "uv": [[1, 2]]})
    assert "uv" in c.refusal().reason
    c.send({"type": "choose", "idd": 1})
    assert "idd" in c.refusal().reason
    c.send({"id": 1})
    assert "'type'" in c.refusal().reason
    c.send({"type": "abort"})
    assert "nothing to abort" in c.refusal().reason
    c.close()


# --- the robot's model and its joint states -------------------------------------------------


def test_the_robots_urdf_names_meshes_that_are_served_and_nothing_else(
    server: ConsoleServer,
) -> None:
    """The view's URDF (made from the installed armar package) has every body joint; each mesh
    it names resolves, relative to it, to a file served with the token, byte for byte the
    package's collision mesh (small: the view is for thin links); without the token everything
    is 401, and a file the URDF does not name (a visual mesh, a path outside) is 404."""
    from urllib.parse import urljoin

    from affordgrasp.console._robot_model import URDF_PATH, view_model

    status, body = _get(server, f"{URDF_PATH}?token={TOKEN}")
    assert status == 200
    root = ET.fromstring(body)
    joints = {j.attrib["name"]: j.attrib["type"] for j in root.iter("joint")}
    assert set(BODY_JOINTS) <= set(joints)
    assert all(joints[j] != "fixed" for j in BODY_JOINTS)
    names = [m.attrib["filename"] for m in root.iter("mesh")]
    assert len(set(names)) == 16 and not root.findall(".//collision")
    total = 0
    for name in sorted(set(names)):
        url = urljoin(URDF_PATH, name)
        assert url.startswith("/robot/mesh/"), name
        status, data = _get(server, f"{url}?token={TOKEN}")
        assert status == 200, url
        path = view_model().mesh_file(url.rsplit("/", 1)[1])
        assert path is not None and path.parent.name == "collision"
        assert data == path.read_bytes()
        total += len(data)
        assert _get(server, url)[0] == 401
    assert total < 400_000, total
    assert _get(server, URDF_PATH)[0] == 401
    for bad in ("platform.obj", "torso.png", "..%2Farmar6.urdf", "nothing.stl"):
        assert _get(server, f"/robot/mesh/{bad}?token={TOKEN}")[0] == 404, bad


@pytest.mark.sim
def test_the_robot_message_carries_the_encoders_and_only_when_something_moved(
    server: ConsoleServer,
) -> None:
    """A watched simulated robot: its first message holds the simulator's joint positions by
    their URDF names and the platform at the origin; an arm motion and a platform drive
    (``drive_to``, which never calls the operator) reach the page at most about ten times a
    second, ending where the robot rests; a robot at rest is not resent however often it is
    sampled; a page that connects then is given the latest state; the robot is not kept
    alive by the operator."""
    from affordgrasp.sim.cell import ROBOT_PREFIX, CellConfig, build_scene
    from affordgrasp.sim.robot import URDF_JOINT_NAMES
    from affordgrasp.sim.sim_robot import SimRobot

    cell, _ = build_scene(
        [], seed=np.random.default_rng(0), config=CellConfig(robot=True, mobile_base=True)
    )
    robot = SimRobot(cell)
    c = Client(server)
    c.until(lambda m: m.type == "hello")
    with pytest.raises(InputError, match="tolerance > 0"):
        server.operator.watch(robot, tolerance=0.0)
    server.operator.watch(robot)
    first = c.until(lambda m: isinstance(m, RobotMessage))
    assert list(first.joints) == list(BODY_JOINTS) and first.base == (0.0, 0.0, 0.0)
    for ours, urdf in URDF_JOINT_NAMES.items():
        qpos = cell.data.qpos[cell.model.joint(ROBOT_PREFIX + ours).qposadr[0]]
        assert first.joints[urdf] == pytest.approx(qpos, abs=2e-4), urdf

    # In real time from here, as a real robot moves: the link's rate is per wall-clock second.
    t0, wall = robot.time(), time.monotonic()
    robot.add_tick_callback(
        lambda r: time.sleep(max(0.0, r.time() - t0 - (time.monotonic() - wall)))
    )
    target = robot.arm_joint_positions("right") + np.array([0.3, 0, 0, 0, -0.3, 0, 0, 0])
    robot.set_arm_targets("right", target)
    assert drive_to(robot, -0.2, 0.1, 0.3, timeout_s=10.0)  # back, away from the table
    robot.wait(1.0)
    server.operator.tick(force=True)
    wall = time.monotonic() - wall
    moving: list[RobotMessage] = []
    while True:
        try:
            m = c.until(lambda m: isinstance(m, RobotMessage), timeout_s=1)
        except AssertionError:
            break
        moving.append(m)
    assert 5 <= len(moving) <= 10 * wall + 5, (len(moving), wall)
    last = moving[-1]
    assert last.base == pytest.approx((-0.2, 0.1, 0.3), abs=2e-3)
    right = [last.joints[j] for j in URDF_JOINT_NAMES.values() if j.endswith("_r1")]
    assert right == pytest.approx(list(target), abs=5e-3)
    assert len({m.base for m in moving}) > 3, "the drive is seen on its way"

    for _ in range(3):  # at rest: sampled, not resent
        robot.wait(0.2)
        server.operator.tick(force=True)
    with pytest.raises(AssertionError, match="no such message"):
        c.until(lambda m: isinstance(m, RobotMessage), timeout_s=0.5)
    late = Client(server)
    assert late.until(lambda m: isinstance(m, RobotMessage)) == server.operator.snapshot()[2]
    late.close()
    c.close()
    # The operator does not keep the robot alive: the loop's thread frees it (and its renderer).
    gone = weakref.ref(robot)
    del robot
    gc.collect()
    assert gone() is None
    server.operator.tick(force=True)


def test_a_robot_without_tick_callbacks_is_sampled_as_the_executor_polls_abort(
    server: ConsoleServer,
) -> None:
    """A robot that does not call back after its ticks (a real driver; here the simulated one
    seen through ``BaseFrameRobot``, which has no callbacks) is sampled when the executor
    polls ``should_abort``: its arm's motion reaches the page."""
    from affordgrasp.execution._stance import BaseFrameRobot
    from affordgrasp.sim.cell import Cell, CellConfig
    from affordgrasp.sim.sim_robot import SimRobot

    sim = SimRobot(Cell([], config=CellConfig(robot=True)))
    robot = BaseFrameRobot(sim, SE3())
    c = Client(server)
    server.operator.watch(robot, interval_s=0.0)
    first = c.until(lambda m: isinstance(m, RobotMessage))
    sim.set_arm_targets("right", sim.arm_joint_positions("right") + 0.3)
    for _ in range(50):  # as the executor does: a control tick, then the abort poll
        sim.wait(sim.control_dt)
        assert not server.operator.should_abort()
    moved = c.until(lambda m: isinstance(m, RobotMessage), timeout_s=5)
    assert moved.joints != first.joints
    c.close()


# --- the operator, with an offer made of real types -----------------------------------------


def _offer(ids: tuple[int, ...]) -> Offer:
    """A look with an affordance per id and a tiny cloud (no robot needed)."""
    k = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    points = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]], np.float32)
    cloud = PointCloud(points, np.full((2, 3), 200, np.uint8), None, "robot")
    frame = CameraFrame(cloud, SE3(), k, None, 0.0)
    box = BoxSpec(center=(0.0, 0.0, 0.0), size=(0.5, 0.5, 0.2))
    affordances = tuple(
        GraspAffordance(SE3.from_rotation_and_translation(np.eye(3), [0, 0.1 * i, 0.1]), 0.05, id=i)
        for i in ids
    )
    return Offer(0, "semi-autonomous", affordances, None, frame, cloud, SceneSpec(SE3(), box, k))


def _deciding(op: ConsoleOperator, offer: Offer) -> tuple[threading.Thread, list[Decision]]:
    """``op.decide(offer)`` on a thread of its own, as the robot loop calls it."""
    got: list[Decision] = []
    t = threading.Thread(target=lambda: got.append(op.decide(offer)), daemon=True)
    t.start()
    return t, got


def test_an_unknown_id_is_refused_and_one_decision_is_taken_per_question(
    server: ConsoleServer,
) -> None:
    """An id not in the offer is refused with the ids there are; the first valid choice is the
    decision; a second page's choice after it is refused, so the loop gets exactly one."""
    a, b = Client(server), Client(server)
    t, got = _deciding(server.operator, _offer((3, 4)))
    offer = a.until(lambda m: isinstance(m, OfferMessage) and m.awaiting)
    assert [r.id for r in offer.affordances] == [3, 4]
    assert (offer.box.center, offer.box.size, offer.box.yaw) == ((0, 0, 0), (0.5, 0.5, 0.2), 0)
    assert a.until(lambda m: isinstance(m, CloudMessage)).points == 2
    a.send({"type": "choose", "id": 99})
    r = a.refusal()
    assert "99" in r.reason and "3-4" in r.reason
    assert got == []
    a.send({"type": "choose", "id": 4})
    t.join(timeout=5)
    assert got == [Choose(4)]
    b.until(lambda m: isinstance(m, OfferMessage) and not m.awaiting)
    b.send({"type": "choose", "id": 3})
    r = b.refusal()
    assert "already taken" in r.reason and "affordance 4" in r.reason
    a.close()
    b.close()


def test_a_switch_asked_for_between_decisions_is_shown_pending_until_it_applies(
    server: ConsoleServer,
) -> None:
    """A mode switch sent while the robot is not asking (it looks, or executes) waits for the
    next decision: every page's state says it is pending, and the next question is answered
    with it, after which nothing is pending."""
    c = Client(server)
    c.until(lambda m: isinstance(m, LogMessage))
    c.send({"type": "mode", "mode": "manual"})
    pending = c.until(lambda m: isinstance(m, StateMessage) and m.pending is not None)
    assert pending.pending == "a switch to manual"
    t, got = _deciding(server.operator, _offer((1,)))
    t.join(timeout=5)
    assert got == [SwitchMode("manual")]
    assert c.until(lambda m: isinstance(m, StateMessage) and m.pending is None)
    c.close()


def test_a_waiting_decision_becomes_stop_when_the_server_shuts_down() -> None:
    """The loop is never left waiting on a console that is gone."""
    s = ConsoleServer(ConsoleOperator(), port=0, token=TOKEN)
    s.start()
    t, got = _deciding(s.operator, _offer((0,)))
    time.sleep(0.2)
    s.stop()
    t.join(timeout=5)
    assert len(got) == 1 and isinstance(got[0], Stop)


def test_a_cloud_is_quantised_to_millimetres_and_sent_only_when_changed() -> None:
    """One point per voxel, positions within half a millimetre, colours kept; the same cloud
    again, or moved by less than a voxel, gives nothing to send; moved by four, it is sent."""
    from affordgrasp.console import CloudStream

    rng = np.random.default_rng(0)
    points = rng.uniform(-0.3, 0.3, (5000, 3))
    colors = rng.integers(0, 255, (5000, 3), dtype=np.uint8)
    data, n = encode_cloud(points, colors, voxel=0.05)
    assert n <= 13**3 and len(data) == 9 * n
    xyz, rgb = decode_cloud(data, n)
    assert n == len(np.unique(np.floor(points / 0.05), axis=0))  # one point a cell
    hits = [int(np.argmin(np.abs(points - p).sum(axis=1))) for p in xyz[:50]]
    assert np.abs(points[hits] - xyz[:50]).max() <= 0.0005 + 1e-6
    assert (colors[hits] == rgb[:50]).all()
    stream = CloudStream(voxel=0.05)
    assert stream.update(points, colors, look=0) is not None
    assert stream.update(points, colors, look=1) is None
    assert stream.update(points + 0.01, colors, look=2) is None  # within a cell: noise
    assert stream.update(points + np.array([0.2, 0.0, 0.0]), colors, look=3) is not None


# --- with the simulated cell ----------------------------------------------------------------


def _episode(
    op: ConsoleOperator, bar: str, mode: str = "semi-autonomous"
) -> tuple[threading.Thread, list[Any]]:
    """One episode with the bar, the console its operator (watching the robot), on a thread."""
    return episode_on_thread(lambda cell, seed: op, bar, mode=mode, on_robot=op.watch)


def _stop_when_asked(c: Client, episode: threading.Thread, timeout_s: float = 240) -> None:
    """Wait for the episode to end; if it asks for another decision, answer stop."""
    end = time.monotonic() + timeout_s
    while episode.is_alive() and time.monotonic() < end:
        try:
            c.until(lambda m: isinstance(m, OfferMessage) and m.awaiting, timeout_s=2)
        except AssertionError:
            continue  # not asked (yet): the episode may be ending
        c.send({"type": "stop"})
    episode.join(timeout=max(end - time.monotonic(), 1))
    assert not episode.is_alive(), "the episode did not end"


def _green(offer: OfferMessage) -> list[int]:
    return [a.id for a in offer.affordances if a.green]


@pytest.mark.sim
def test_choosing_a_green_hand_executes_exactly_that_grasp(server: ConsoleServer, bar: str) -> None:
    """A page chooses the last green affordance by id: the robot executes that one (the
    referee's record names it), a second page's choice during the execution is refused, and
    the log tells the execution's outcome."""
    a, b = Client(server), Client(server)
    t, out = _episode(server.operator, bar)
    offer = a.until(lambda m: isinstance(m, OfferMessage) and m.awaiting, timeout_s=240)
    green = _green(offer)
    assert green, f"the bar should get a green affordance: {offer.affordances}"
    cloud = a.until(lambda m: isinstance(m, CloudMessage), timeout_s=10)
    data = a.ws.recv(timeout=10)  # the cloud itself, right after its announcement
    assert isinstance(data, bytes) and len(data) == cloud.bytes == 9 * cloud.points > 0
    a.send({"type": "choose", "id": green[-1]})
    b.until(lambda m: isinstance(m, StateMessage) and m.execution_phase is not None, 60)
    b.send({"type": "choose", "id": green[0]})
    assert "execution is running" in b.refusal().reason
    log = a.until(
        lambda m: isinstance(m, LogMessage) and any(e.kind == "execution" for e in m.entries),
        timeout_s=240,
    )
    (entry,) = [e for e in log.entries if e.kind == "execution"]
    assert entry.outcome in ("placed", "failed", "aborted")
    _stop_when_asked(a, t)
    (result,) = out
    assert not isinstance(result, BaseException), result
    assert result.grasp_executions == 1
    assert result.grasps[0].affordance["id"] == green[-1]
    assert result.grasps[0].success == (entry.outcome == "placed")
    a.close()
    b.close()


@pytest.mark.sim
def test_abort_stops_a_running_grasp(server: ConsoleServer, bar: str) -> None:
    """An abort sent while the arm moves ends the execution as aborted, and the log says so."""
    c = Client(server)
    t, out = _episode(server.operator, bar)
    offer = c.until(lambda m: isinstance(m, OfferMessage) and m.awaiting, timeout_s=240)
    c.send({"type": "choose", "id": _green(offer)[-1]})
    c.until(lambda m: isinstance(m, StateMessage) and m.execution_phase is not None, 60)
    c.send({"type": "abort"})
    log = c.until(
        lambda m: isinstance(m, LogMessage) and any(e.kind == "execution" for e in m.entries),
        timeout_s=240,
    )
    assert [e.outcome for e in log.entries if e.kind == "execution"] == ["aborted"]
    kinds = [e.kind for m in c.seen if isinstance(m, LogMessage) for e in m.entries]
    assert "abort" in kinds and kinds.index("abort") < kinds.index("execution")
    _stop_when_asked(c, t)
    (result,) = out
    assert not isinstance(result, BaseException), result
    assert [g.success for g in result.grasps] == [False]
    c.close()


def _pixel(image: Any, point_robot: np.ndarray) -> list[float]:
    """Where a robot-frame point (m) lands on the look's camera image, (u, v) pixels."""
    T_robot_camera = SE3(np.array(image.T_robot_camera))
    x, y, z = T_robot_camera.inverse().apply(point_robot.reshape(1, 3))[0]
    return [image.fx * x / z + image.cx, image.fy * y / z + image.cy]


@pytest.mark.sim
def test_a_line_drawn_in_manual_mode_executes_a_grasp(server: ConsoleServer, bar: str) -> None:
    """A line along the bar, drawn on the offered image in the manual mode, is executed as a
    grasp by line, and its outcome is logged."""
    from scipy.spatial.transform import Rotation

    c = Client(server)
    t, out = _episode(server.operator, bar, mode="manual")
    offer = c.until(lambda m: isinstance(m, OfferMessage) and m.awaiting, timeout_s=240)
    assert offer.mode == "manual" and offer.affordances, "the bar is seen"
    # Along the bar: across the closing direction of a grasp the extractor found on it.
    a = max(offer.affordances, key=lambda a: a.position[2])
    w, x, y, z = a.quaternion
    along = Rotation.from_quat([x, y, z, w]).as_matrix()[:, 1]
    centre = np.array(a.position)
    uv = [_pixel(offer.image, centre + s * 0.06 * along) for s in (-1, 1)]
    c.send({"type": "line", "uv": uv, "look": offer.look + 1})
    assert "draw it again" in c.refusal().reason
    c.send({"type": "line", "uv": uv, "look": offer.look})
    log = c.until(
        lambda m: isinstance(m, LogMessage) and any(e.kind == "execution" for e in m.entries),
        timeout_s=240,
    )
    kinds = [e.kind for m in c.seen if isinstance(m, LogMessage) for e in m.entries]
    assert "line" in kinds
    (entry,) = [e for e in log.entries if e.kind == "execution"]
    _stop_when_asked(c, t)
    (result,) = out
    assert not isinstance(result, BaseException), result
    assert result.grasps[0].by == "line" and result.grasps[0].mode == "manual"
    assert result.grasps[0].success == (entry.outcome == "placed")
    c.close()
