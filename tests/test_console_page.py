"""The console's page in a real browser: Debian's headless Chromium (WebGL through SwiftShader)
driven by Playwright, against a real console server on a free loopback port and (marked sim)
the simulated cell behind it. What the canvas shows is checked by its pixels."""

from __future__ import annotations

import os
import re
import threading
import time
from typing import Any

import numpy as np
import pytest

from _browser import (
    COUNT_DRAWN,
    TOKEN,
    clickable_green,
    end_episode,
    episode,
    offer_with_a_pull,
    open_page,
    result_of,
    the_one_grasp,
    wait_for_choice,
)
from affordgrasp.console import ConsoleServer
from affordgrasp.loop import Choose, LoopEvent

# --- without the cell -----------------------------------------------------------------------


def test_a_page_without_the_token_gets_401(browser: Any, server: ConsoleServer) -> None:
    """The page, its module and three.js, without the token or with a wrong one: 401, and the
    page's text is not served."""
    page = browser.new_page()
    base = f"http://127.0.0.1:{server.port}"
    for path in ("/", "/?token=wrong", "/page/console.js", "/vendor/three/build/three.module.js"):
        response = page.goto(base + path)
        assert response is not None and response.status == 401, path
        assert "console" not in response.text() and "three" not in response.text()
    response = page.goto(f"{base}/vendor/three/build/three.module.js?token={TOKEN}")
    assert response is not None and response.status == 200
    assert page.request.get(f"{base}/vendor/three/package.json?token={TOKEN}").status == 404
    assert page.request.get(f"{base}/vendor/three/build/../../three?token={TOKEN}").status == 404
    page.close()


def test_the_escape_key_sends_an_abort(browser: Any, server: ConsoleServer) -> None:
    """Escape is the Abort button's key: pressed with nothing running, the abort reaches the
    robot's operator, which says there is nothing to abort."""
    page = open_page(browser, server)
    page.wait_for_function("document.getElementById('st-link').textContent === 'connected'")
    page.keyboard.press("Escape")
    page.locator("#log li.refused", has_text="nothing to abort").wait_for(timeout=5_000)
    assert page.errors == []
    page.close()


def test_the_page_connects_and_reconnects_when_the_link_drops(
    browser: Any, server: ConsoleServer
) -> None:
    """The page loads three.js through its import map, draws (the floor's grid) and says
    it is connected; a dropped websocket is reopened by itself."""
    page = open_page(browser, server)
    page.wait_for_function("document.getElementById('st-link').textContent === 'connected'")
    assert page.inner_text("#st-mode") == "semi-autonomous"
    assert page.evaluate(COUNT_DRAWN) > 0
    # What the loop logged shows once, with the episode's figures, before and after a drop.
    for kind, detail, outcome in [("look", "look 0", None), ("execution", "placed", "placed")]:
        server.operator.notify(
            LoopEvent(1.0, kind, "semi-autonomous", detail, time.time(), outcome)
        )
    page.wait_for_function("document.querySelectorAll('#log li').length === 2")
    assert page.inner_text("#figures").startswith("1 grasp: 1 placed, 0 failed")
    page.evaluate("window.console_debug.link().close()")
    page.wait_for_function("document.getElementById('st-link').textContent === 'reconnecting'")
    page.wait_for_function(
        "document.getElementById('st-link').textContent === 'connected'", timeout=10_000
    )
    page.wait_for_timeout(300)  # the snapshot's log has come
    assert page.locator("#log li").count() == 2, "the log so far replaces what was listed"
    assert page.inner_text("#figures").startswith("1 grasp: 1 placed, 0 failed")
    assert page.errors == []
    page.close()


def test_a_pull_the_robot_offers_is_drawn_and_chosen_by_a_click(
    browser: Any, server: ConsoleServer
) -> None:
    """The robot's offer of a pull shows as an arrow beside the hands; a click on it answers
    the robot's question with that pull's id. Pointing at a red hand says why it is red, and
    red hands can be hidden."""
    page = open_page(browser, server)
    offer = offer_with_a_pull()
    got: list[Any] = []
    t = threading.Thread(target=lambda: got.append(server.operator.decide(offer)), daemon=True)
    t.start()
    page.wait_for_function(
        "window.console_debug.pulls_shown().length === 1", timeout=10_000, polling=100
    )
    assert "1 pull" in page.inner_text("#st-offer")
    # The known box is outlined where the offer says it is.
    outline = page.evaluate(
        "(() => { const b = window.console_debug.boxOutline;"
        " return [b.visible, b.position.toArray(), b.scale.toArray()]; })()"
    )
    assert outline == [True, [0.8, 0.0, 0.75], [0.4, 0.4, 0.2]]
    # Pointing at the red hand says why it is red; unticked, red hands are neither drawn nor
    # picked.
    red = page.evaluate("window.console_debug.screenOf(2)")
    page.mouse.move(red["x"], red["y"])
    page.wait_for_selector("#tip:not([hidden])", timeout=5_000)
    assert page.inner_text("#tip") == "affordance 2 (red): right: no IK"
    page.uncheck("#show-red")
    assert page.evaluate(f"window.console_debug.pickAt({red['x']}, {red['y']})") is None
    assert [a["id"] for a in page.evaluate("window.console_debug.hands_shown()")] == [0]
    page.check("#show-red")
    at = page.evaluate("window.console_debug.screenOf(1)")
    assert page.evaluate(f"window.console_debug.pickAt({at['x']}, {at['y']})") == 1
    page.mouse.click(at["x"], at["y"])
    t.join(timeout=10)
    assert got == [Choose(1)]
    assert page.errors == []
    page.close()


# --- with the simulated cell ----------------------------------------------------------------


@pytest.mark.sim
def test_the_canvas_draws_the_cloud_and_clicking_a_green_hand_executes_it(
    browser: Any, server: ConsoleServer, bar: str
) -> None:
    """The first cloud shows on the canvas (its pixels, counted with and without it); a click
    on a green hand, at the point three.js projects it to, makes the robot execute that very
    grasp, and the page's log shows the execution's outcome."""
    page = open_page(browser, server)
    t, out = episode(server, bar)
    page.wait_for_function(
        "window.console_debug.cloud.geometry.getAttribute('position')?.count > 0"
        " && window.console_debug.hands_shown().length > 0",
        timeout=240_000,
        polling=500,
    )
    n_points = page.evaluate("window.console_debug.cloud.geometry.getAttribute('position').count")
    assert page.evaluate("window.console_debug.hands.visible = false; 1")
    with_cloud = page.evaluate(COUNT_DRAWN)
    page.evaluate("window.console_debug.cloud.visible = false")
    without = page.evaluate(COUNT_DRAWN)
    page.evaluate("window.console_debug.cloud.visible = window.console_debug.hands.visible = true")
    assert with_cloud - without > 5000, (n_points, with_cloud, without)
    with_hands = page.evaluate(COUNT_DRAWN)
    assert with_hands > with_cloud, "the hands are drawn over the cloud"

    page.wait_for_function(
        "document.getElementById('st-offer').textContent.includes('waiting')", timeout=60_000
    )
    chosen, at = clickable_green(page)
    page.mouse.click(at["x"], at["y"])
    page.wait_for_function(
        "window.console_debug.executionPhasesSeen().includes('pre_pose')", timeout=60_000
    )
    shot = os.environ.get("AFFORDGRASP_CONSOLE_SCREENSHOT")
    if shot:  # docs/console.png: the page during a grasp, the hand closing on the bar
        page.evaluate(  # the phase may pass between two polls: watched as it changes
            """() => new Promise((done) => {
              const el = document.getElementById('st-phase');
              new MutationObserver((_, o) => {
                if (/close|lift/.test(el.textContent)) { o.disconnect(); done(); }
              }).observe(el, { childList: true, subtree: true, characterData: true });
            })"""
        )
        page.screenshot(path=shot)
    outcome = page.locator("#log li.placed, #log li.failed, #log li.aborted")
    outcome.first.wait_for(timeout=240_000)
    text = outcome.first.inner_text()
    assert "execution" in text
    age = page.inner_text("#st-age")  # the look shown, in the server's time
    assert re.fullmatch(r"look \d+, \d+\.\d s old", age), age
    figures = page.evaluate("window.console_debug.figures()")
    assert figures["grasps"] == 1 and figures["placed"] == ("placed" in text)
    end_episode(page, t)
    assert the_one_grasp(out, text).affordance["id"] == chosen
    assert page.errors == []
    page.close()


@pytest.mark.sim
def test_the_abort_button_stops_a_running_grasp(
    browser: Any, server: ConsoleServer, bar: str
) -> None:
    """Abort pressed while the arm moves ends the execution as aborted, and the log says so
    (the cell at the robot's real pace, as the console's default)."""
    page = open_page(browser, server)
    t, out = episode(server, bar, speed=1.0)
    wait_for_choice(page)
    _, at = clickable_green(page)
    page.mouse.click(at["x"], at["y"])
    page.wait_for_function(
        "window.console_debug.executionPhasesSeen().includes('pre_pose')", timeout=60_000
    )
    page.click("#abort")
    page.locator("#log li.aborted").first.wait_for(timeout=240_000)
    end_episode(page, t)
    assert [g.success for g in result_of(out).grasps] == [False]
    assert page.errors == []
    page.close()


def _along_the_bar(offer: dict[str, Any]) -> list[list[float]]:
    """(u, v) pixels of a 12 cm line along the bar on the offer's image: across the closing
    direction of the highest grasp the extractor found on it (the test's operator knows where
    the bar is)."""
    from scipy.spatial.transform import Rotation

    from affordgrasp.geometry import SE3

    a = max(offer["affordances"], key=lambda a: a["position"][2])
    w, x, y, z = a["quaternion"]
    along = Rotation.from_quat([x, y, z, w]).as_matrix()[:, 1]
    image = offer["image"]
    T_camera_robot = SE3(np.array(image["T_robot_camera"])).inverse()
    uv = []
    for s in (-1, 1):
        px, py, pz = T_camera_robot.apply((np.array(a["position"]) + s * 0.06 * along)[None])[0]
        uv.append([image["fx"] * px / pz + image["cx"], image["fy"] * py / pz + image["cy"]])
    return uv


@pytest.mark.sim
def test_a_line_drawn_on_the_camera_image_in_manual_mode_executes_a_grasp(
    browser: Any, server: ConsoleServer, bar: str
) -> None:
    """In the manual mode the page shows the look's camera image; a line dragged along the
    bar on it is sent, the robot grasps across it, and the log shows the outcome. A slip (a
    drag too short to be a line) sends nothing."""
    page = open_page(browser, server)
    t, out = episode(server, bar, mode="manual")
    page.wait_for_function(
        "document.getElementById('st-offer').textContent.includes('waiting')"
        " && window.console_debug.camera2d.loaded()",
        timeout=240_000,
        polling=500,
    )
    assert page.is_visible("#camera") and "drag a line" in page.inner_text("#camera .hint")
    assert page.evaluate("window.console_debug.hands_shown().length") == 0, "no hands to choose"
    offer = page.evaluate("window.console_debug.offer()")
    assert offer["mode"] == "manual" and offer["image"]["url"]
    ends = [
        page.evaluate(f"window.console_debug.camera2d.toClient({u}, {v})")
        for u, v in _along_the_bar(offer)
    ]
    page.mouse.move(ends[0]["x"], ends[0]["y"])  # a slip first
    page.mouse.down()
    page.mouse.move(ends[0]["x"] + 2, ends[0]["y"] + 1)
    page.mouse.up()
    page.locator("#log li.refused", has_text="drag further").wait_for(timeout=5_000)
    assert "waiting" in page.inner_text("#st-offer")
    page.mouse.move(ends[0]["x"], ends[0]["y"])
    page.mouse.down()
    page.mouse.move(ends[1]["x"], ends[1]["y"], steps=8)
    page.mouse.up()
    page.locator("#log li", has_text="line").first.wait_for(timeout=60_000)
    outcome = page.locator("#log li.placed, #log li.failed, #log li.aborted")
    outcome.first.wait_for(timeout=240_000)
    text = outcome.first.inner_text()
    end_episode(page, t)
    grasp = the_one_grasp(out, text)
    assert grasp.by == "line" and grasp.mode == "manual"


@pytest.mark.sim
def test_the_canvas_draws_the_robot_where_its_encoders_put_it(
    browser: Any, server: ConsoleServer
) -> None:
    """ARMAR-6 (its URDF and meshes, fetched with the token) shows on the canvas, its pixels
    counted with and without it; its hands and head camera are where the robot's own kinematics
    put its TCPs and camera, within a centimetre, before and after the right arm, the torso and
    the head move and the platform drives and turns; the arm moves on the screen."""
    import numpy as np

    from affordgrasp.robot import ARMS, drive_to
    from affordgrasp.sim.cell import CellConfig, build_scene
    from affordgrasp.sim.sim_robot import SimRobot

    cell, _ = build_scene(
        [], seed=np.random.default_rng(0), config=CellConfig(robot=True, mobile_base=True)
    )
    robot = SimRobot(cell)
    server.operator.watch(robot)
    page = open_page(browser, server)
    page.wait_for_function(
        "window.console_debug.robot.loaded && window.console_debug.robot.latest !== null",
        timeout=30_000,
    )
    assert page.evaluate("window.console_debug.robot.error") is None
    wrist = {"right": "arm_t8_r1", "left": "arm_t8_r0"}  # the URDF's last link of each arm

    def tcp_offset(arm: str) -> list[float]:
        """The TCP in the last wrist link's frame (the simulated hand's, a fixed offset)."""
        d, layout = cell.data, robot.layout
        body = d.body(layout.arm_bodies(arm)[-1])
        R = body.xmat.reshape(3, 3)
        return [float(v) for v in R.T @ (d.site(layout.tcp_site(arm)).xpos - body.xpos)]

    def camera_offset() -> list[float]:
        """The head camera in the head link's frame (the URDF's upper_neck)."""
        d, layout = cell.data, robot.layout
        head = d.body(layout.prefix + "head")
        R = head.xmat.reshape(3, 3)
        return [float(v) for v in R.T @ (d.cam(layout.head_camera).xpos - head.xpos)]

    def hands_where_the_kinematics_say() -> None:
        """The drawn TCPs and head camera are where the robot's kinematic model has them."""
        debug = "window.console_debug.robot"
        for arm in ARMS:
            drawn = page.evaluate(f"{debug}.pointOf('{wrist[arm]}', {tcp_offset(arm)})")
            assert np.linalg.norm(np.subtract(drawn, robot.tcp_pose(arm).translation)) < 0.01
        drawn = page.evaluate(f"{debug}.pointOf('upper_neck', {camera_offset()})")
        assert np.linalg.norm(np.subtract(drawn, robot.camera_pose().translation)) < 0.01

    hands_where_the_kinematics_say()
    shown = page.evaluate(COUNT_DRAWN)
    page.evaluate("window.console_debug.robot.group.visible = false")
    hidden = page.evaluate(COUNT_DRAWN)
    page.evaluate("window.console_debug.robot.group.visible = true")
    assert shown - hidden > 20_000, (shown, hidden)
    before = page.evaluate(f"window.console_debug.robotScreenOf('{wrist['right']}')")

    robot.set_arm_targets(
        "right", robot.arm_joint_positions("right") + np.array([0.4, 0, 0, 0, -0.4, 0, 0, 0])
    )
    # The torso and head, which the loop never moves: straight to their servos.
    for joint, value in (("torso", -0.1), ("head_pan", 0.4), ("head_tilt", 0.5)):
        cell.data.ctrl[cell.model.actuator(robot.layout.prefix + joint).id] = value
    assert drive_to(robot, -0.2, 0.1, 0.3, timeout_s=10.0)
    robot.wait(1.0)
    server.operator.tick(force=True)
    page.wait_for_function(
        f"window.console_debug.robot.latest.t >= {round(robot.time(), 3) - 1e-6}", timeout=10_000
    )
    hands_where_the_kinematics_say()
    after = page.evaluate(f"window.console_debug.robotScreenOf('{wrist['right']}')")
    assert np.hypot(after["x"] - before["x"], after["y"] - before["y"]) > 30, (before, after)
    assert page.errors == []
    page.close()


def test_a_robot_model_that_cannot_load_is_said_in_the_log_without_the_token(
    browser: Any, server: ConsoleServer
) -> None:
    """When the server cannot give the robot's URDF (no armar package: 503), the page says so
    in its log, never shows the token, draws no robot and goes on working."""
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.errors = []
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    page.route("**/robot/armar6.urdf*", lambda route: route.fulfill(status=503, body="no armar"))
    page.goto(f"http://127.0.0.1:{server.port}/?token={TOKEN}")
    page.wait_for_function("window.console_debug?.robot.error", timeout=10_000)
    log = page.inner_text("#log")
    assert "robot's model did not load" in log and "503" in log and TOKEN not in log
    assert page.evaluate("window.console_debug.robot.group.visible") is False
    page.wait_for_function("document.getElementById('st-link').textContent === 'connected'")
    assert page.errors == []
    page.close()
