"""What the tests of the console's page share: Debian's headless Chromium (WebGL through
SwiftShader) driven by Playwright, a page of a real console server, and a one-bar episode of the
simulated cell behind it. The fixtures ``browser`` and ``server`` are in ``conftest.py``."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from _episode_thread import episode_on_thread
from affordgrasp.console import ConsoleOperator, ConsoleServer

TOKEN = "page-test-token"
CHROMIUM = "/usr/bin/chromium"
VIEWPORT = {"width": 1280, "height": 800}
SIDE_PX = 320  # the side panel's width (index.html): the view is the rest
# Headless, WebGL in software (without --enable-unsafe-swiftshader it silently draws nothing),
# nothing fetched in the background, and loopback never sent to the machine's HTTP proxy.
ARGS = [
    "--headless",
    "--no-sandbox",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--no-proxy-server",
]
# Pixels of the canvas that differ from its background (#16181d) by more than this, summed over
# R, G and B, are drawn ones.
COUNT_DRAWN = """() => {
  const d = window.console_debug, c = d.renderer.domElement;
  d.render();  // now, into the preserved drawing buffer: read in the same task
  const t = document.createElement('canvas');
  t.width = c.width; t.height = c.height;
  const x = t.getContext('2d');
  x.drawImage(c, 0, 0);
  const px = x.getImageData(0, 0, t.width, t.height).data;
  let n = 0;
  for (let i = 0; i < px.length; i += 4)
    if (Math.abs(px[i] - 0x16) + Math.abs(px[i + 1] - 0x18) + Math.abs(px[i + 2] - 0x1d) > 30) n++;
  return n;
}"""


def open_page(browser: Any, s: ConsoleServer, query: str = "") -> Any:
    """A page of the console (``query`` added to its URL, e.g. ``&xr=emulate``), its errors
    collected (``page.errors``)."""
    page = browser.new_page(viewport=VIEWPORT)
    page.errors = []
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    response = page.goto(f"http://127.0.0.1:{s.port}/?token={TOKEN}{query}")
    assert response is not None and response.status == 200
    page.wait_for_function("window.console_debug !== undefined", timeout=10_000)
    return page


def episode(
    s: ConsoleServer, bar: str, mode: str = "semi-autonomous", *, speed: float | None = None
) -> tuple[threading.Thread, list[Any]]:
    """One episode with the bar, the console its operator, on a thread; the clouds cropped to
    the cell's boxes and the robot watched as ``affordgrasp console --sim`` does, and with
    ``speed`` paced as it is (1: real time; None: as fast as it goes)."""
    from affordgrasp.console import CropRegion
    from affordgrasp.sim.pace import Pacer

    def factory(cell: Any, seed: int) -> ConsoleOperator:
        s.crop_to(CropRegion((cell.source_box, cell.target_box)))
        return s.operator

    def on_robot(robot: Any) -> None:
        s.operator.watch(robot)
        if speed is not None:
            robot.add_tick_callback(Pacer(speed))

    return episode_on_thread(factory, bar, mode=mode, on_robot=on_robot)


def offer_with_a_pull() -> Any:
    """A look (real types, no robot) with an unlabelled hand, a red one and a pull beside a
    small cloud."""
    from affordgrasp.affordances import FeasibilityLabels, GraspAffordance, PullAffordance
    from affordgrasp.geometry import SE3, BoxSpec
    from affordgrasp.io import CameraIntrinsics, PointCloud, SceneSpec
    from affordgrasp.loop import Offer, PullOffer
    from affordgrasp.robot import CameraFrame

    k = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    rng = np.random.default_rng(0)
    points = (rng.uniform(-0.15, 0.15, (400, 3)) * [1, 1, 0.1] + [0.8, 0.0, 0.8]).astype(np.float32)
    cloud = PointCloud(points, np.full((400, 3), 180, np.uint8), None, "robot")
    frame = CameraFrame(cloud, SE3(), k, None, 0.0)
    box = BoxSpec(center=(0.8, 0.0, 0.75), size=(0.4, 0.4, 0.2))
    hand = GraspAffordance(
        SE3.from_rotation_and_translation(np.eye(3), [0.75, 0.08, 0.85]), 0.05, id=0
    )
    why = FeasibilityLabels(reachable=False, collision_free=False, reason="right: no IK")
    red = GraspAffordance(
        SE3.from_rotation_and_translation(np.eye(3), [0.75, -0.1, 0.85]), 0.05, id=2, labels=why
    )
    pull = PullAffordance(np.array([0.85, -0.08, 0.82]), np.array([-1.0, 0.0, 0.0]), 0.08, 0, 0.01)
    return Offer(
        0,
        "semi-autonomous",
        (hand, red),
        None,
        frame,
        cloud,
        SceneSpec(SE3(), box, k),
        pulls=(PullOffer(1, pull, "right"),),
    )


def result_of(out: list[Any]) -> Any:
    """The finished episode's result (``episode``'s list), or the error it raised."""
    (result,) = out
    assert not isinstance(result, BaseException), result
    return result


def the_one_grasp(out: list[Any], logged: str) -> Any:
    """The episode's only grasp execution, whose outcome the page's log line ``logged`` gave."""
    result = result_of(out)
    assert result.grasp_executions == 1
    (grasp,) = result.grasps
    assert grasp.success == ("placed" in logged)
    return grasp


def wait_for_choice(page: Any) -> None:
    """Until the robot offers hands and waits for the operator's choice, and the view has
    been pointed at the cloud (its announcement follows the offer's: screen positions taken
    before would not be where a click lands)."""
    page.wait_for_function(
        "document.getElementById('st-offer').textContent.includes('waiting')"
        " && window.console_debug.hands_shown().length > 0 && window.console_debug.framed()",
        timeout=240_000,
        polling=500,
    )


def end_episode(page: Any, episode: threading.Thread, timeout_s: float = 240) -> None:
    """Press Stop whenever the robot asks for a decision, until the episode ends."""
    end = time.monotonic() + timeout_s
    while episode.is_alive() and time.monotonic() < end:
        if "waiting for your choice" in page.inner_text("#st-offer"):
            page.click("#stop")
        episode.join(timeout=1)
    assert not episode.is_alive(), "the episode did not end"


def green_ids(page: Any) -> list[int]:
    """The ids of the green hands shown."""
    ids: list[int] = page.evaluate(
        "window.console_debug.hands_shown().filter((a) => a.green).map((a) => a.id)"
    )
    assert ids, "the bar should get a green hand"
    return ids


def clickable_green(page: Any) -> tuple[int, dict[str, float]]:
    """A green hand and the screen point where a click reaches it (not another hand)."""
    ids = green_ids(page)
    width, height = VIEWPORT["width"], VIEWPORT["height"]
    for i in reversed(ids):
        at = page.evaluate(f"window.console_debug.screenOf({i})")
        inside = at is not None and 0 < at["x"] < width - SIDE_PX and 30 < at["y"] < height
        if inside and page.evaluate(f"window.console_debug.pickAt({at['x']}, {at['y']})") == i:
            return i, at
    raise AssertionError(f"no green hand of {ids} is clickable in view")
