"""The console's page in VR: headless Chromium with Meta's WebXR emulator (IWER, a Quest 3 with
Touch controllers; the page loads it for ``xr=emulate``), against a real console server and the
simulated cell. The Enter VR button is clicked as an operator would; the emulated controllers
are posed and their buttons pressed through IWER, as a headset's runtime would report them."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeout

from _browser import (
    end_episode,
    episode,
    green_ids,
    offer_with_a_pull,
    open_page,
    result_of,
    the_one_grasp,
    wait_for_choice,
)
from affordgrasp.console import ConsoleServer
from affordgrasp.loop import Choose

# xr-standard button indices of a Touch controller (xr.js's mapping).
TRIGGER, A, B = 0, 4, 5
BUTTON_ID = {TRIGGER: "trigger", A: "a-button", B: "b-button"}
# Poses the right controller at 0.35 m from hand `id`'s pick box, along one of a few
# directions (the k-th), its ray (-z) through the box's centre. In three.js's XR scene space,
# which is the emulator's local-floor space (y up).
AIM = """([id, k]) => {
  const d = window.console_debug;
  const hand = d.hands.children.find((c) => c.userData.id === id);
  const V = d.world.position.constructor, Q = d.world.quaternion.constructor;
  const target = hand.userData.pick.getWorldPosition(new V());
  const back = [  // from the target back towards where the controller is held
    new V(0, 1.3, 0).sub(target), new V(0, 1, 0), new V(0.5, 1, 0.5), new V(-0.5, 1, 0.5),
    new V(0.5, 0.3, 1), new V(-0.5, 0.3, 1),
  ][k].normalize();
  const at = target.clone().addScaledVector(back, 0.35);
  const q = new Q().setFromUnitVectors(new V(0, 0, -1), back.clone().negate());
  const right = d.xr.xrDevice.controllers.right;
  right.position.set(at.x, at.y, at.z);
  right.quaternion.set(q.x, q.y, q.z, q.w);
  return true;
}"""
N_AIMS = 6
# Pixels of the canvas (the emulator draws the session into it) that are the hands' green, after
# two more frames of the session.
GREEN_DRAWN = """() => new Promise((done) => {
  const d = window.console_debug, session = d.renderer.xr.getSession();
  session.requestAnimationFrame(() => session.requestAnimationFrame(() => setTimeout(() => {
    const c = d.renderer.domElement, t = document.createElement('canvas');
    t.width = c.width; t.height = c.height;
    const x = t.getContext('2d');
    x.drawImage(c, 0, 0);
    const px = x.getImageData(0, 0, t.width, t.height).data;
    let n = 0;
    for (let i = 0; i < px.length; i += 4)
      if (px[i + 1] > 120 && px[i] < 100 && px[i + 2] < 130) n++;
    done(n);
  })));
})"""
RIGHT = "window.console_debug.xr.xrDevice.controllers.right"
# Holds the right controller's button down the moment the page shows an execution's phase: the
# simulated arm's grasp lasts about 3 s of wall time, less than the page's lag behind the server
# plus a Playwright round trip can be when SwiftShader renders the session on a busy machine.
HOLD_WHEN_RUNNING = f"""(button) => {{
  const el = document.getElementById('st-phase');
  const seen = new MutationObserver(() => {{
    if (!el.textContent.includes('(')) return;
    seen.disconnect();
    {RIGHT}.updateButtonValue(button, 1);
  }});
  seen.observe(el, {{ childList: true, subtree: true, characterData: true }});
}}"""


def _open_emulated(browser: Any, server: ConsoleServer, query: str = "&xr=emulate") -> Any:
    """A page of the console with the emulator; ``page.errors`` also gets what is logged as an
    error: an exception in a session's frame callback is reported only so (WebXR; IWER)."""
    page = open_page(browser, server, query)
    page.on("console", lambda m: m.type == "error" and page.errors.append(m.text))
    return page


def _enter_vr(page: Any) -> None:
    """Click Enter VR (shown once the emulator says immersive-vr is supported) and wait for the
    session (the page's emulated headset looks down at the box, as an operator at it does)."""
    page.wait_for_function("window.console_debug.xr.supported === true", timeout=10_000)
    assert page.inner_text("#xr") == "Enter VR"
    page.click("#xr")
    page.wait_for_function("window.console_debug.renderer.xr.isPresenting", timeout=10_000)


def _aim_right_at(page: Any, ids: list[int]) -> int:
    """Point the right controller at one of the hands ``ids`` so that its ray meets that hand
    first (as the page sees it, a frame later); its id."""
    for i in reversed(ids):
        for k in range(N_AIMS):
            page.evaluate(AIM, [i, k])
            try:
                page.wait_for_function(
                    f"window.console_debug.xr.aimedAt().right === {i}", timeout=2_000
                )
            except PlaywrightTimeout:  # another hand is in the way: another direction
                continue
            return i
    raise AssertionError(f"the right controller's ray met none of the hands {ids} first")


# Resolves after `n` more frames of the session: what the emulator was told before, the page's
# frames have seen by then, however slowly SwiftShader draws them on a busy machine.
XR_FRAMES = """(n) => new Promise((done) => {
  const session = window.console_debug.renderer.xr.getSession();
  let k = 0;
  const frame = () => (++k >= n ? done(true) : session.requestAnimationFrame(frame));
  session.requestAnimationFrame(frame);
})"""


def _press(page: Any, button: int) -> None:
    """Press the right controller's button, hold it for two of the session's frames (it acts
    once, on the way down; a trigger selects on the way up), and let it go."""
    page.evaluate(f"{RIGHT}.updateButtonValue('{BUTTON_ID[button]}', 1)")
    page.evaluate(XR_FRAMES, 2)
    _release(page, button)


def _release(page: Any, button: int) -> None:
    """Let the right controller's button go, for two of the session's frames."""
    page.evaluate(f"{RIGHT}.updateButtonValue('{BUTTON_ID[button]}', 0)")
    page.evaluate(XR_FRAMES, 2)


def test_without_a_headset_or_the_emulator_no_enter_vr_is_offered(
    browser: Any, server: ConsoleServer
) -> None:
    """Headless Chromium has no immersive-vr: the page says so by hiding Enter VR, and works."""
    page = _open_emulated(browser, server, "")
    page.wait_for_function("window.console_debug.xr.supported === false", timeout=10_000)
    assert not page.is_visible("#xr")
    assert page.evaluate("window.console_debug.xr.xrDevice") is None
    page.wait_for_function("document.getElementById('st-link').textContent === 'connected'")
    assert page.errors == []
    page.close()


def test_the_vr_stance_is_beside_the_known_box_facing_it_however_it_turns(
    browser: Any, server: ConsoleServer
) -> None:
    """The operator stands on the known box's +y side, its standoff from the side wall, facing
    the box's centre, for a box turned any way (not a spot fitted to the simulated cell's)."""
    page = open_page(browser, server)
    stances = page.evaluate(
        """async () => {
          const { stanceOf } = await import('/page/xr.js');
          return [0, 0.7, Math.PI / 2, -2.5].map((yaw) => {
            const s = stanceOf({ center: [1.0, -0.4, 0.9], size: [0.5, 0.6, 0.2], yaw });
            return [s.at.x, s.at.y, s.at.z, s.facing.x, s.facing.y, s.facing.z];
          });
        }"""
    )
    for yaw, (x, y, z, fx, fy, fz) in zip([0, 0.7, np.pi / 2, -2.5], stances, strict=True):
        to_centre = np.array([1.0 - x, -0.4 - y])
        assert z == 0 and fz == 0
        assert np.linalg.norm(to_centre) == pytest.approx(0.3 + 0.47)
        assert np.allclose(to_centre / np.linalg.norm(to_centre), [fx, fy])
        # On the box's own +y side.
        assert np.dot(-to_centre, [-np.sin(yaw), np.cos(yaw)]) == pytest.approx(0.77)
    assert page.errors == []
    page.close()


def test_in_emulated_vr_the_trigger_on_a_pull_chooses_it(
    browser: Any, server: ConsoleServer
) -> None:
    """A pull the robot offers is a target for the rays as a hand is: the trigger on it
    answers the robot's question with that pull's id."""
    page = _open_emulated(browser, server)
    got: list[Any] = []
    offer = offer_with_a_pull()
    t = threading.Thread(target=lambda: got.append(server.operator.decide(offer)), daemon=True)
    t.start()
    page.wait_for_function(
        "window.console_debug.pulls_shown().length === 1", timeout=10_000, polling=100
    )
    _enter_vr(page)
    assert _aim_right_at(page, [1]) == 1
    _press(page, TRIGGER)
    t.join(timeout=10)
    assert got == [Choose(1)]
    assert page.errors == []
    page.close()


@pytest.mark.sim
def test_in_emulated_vr_the_trigger_on_a_green_hand_executes_it(
    browser: Any, server: ConsoleServer, bar: str
) -> None:
    """With the emulator, Enter VR starts an immersive session in which the robot frame stands
    upright with the box in front of the operator and the green hands drawn; the right
    controller's ray on a green hand is said on the left controller's panel, its trigger makes
    the robot execute that very grasp, and the log shows the outcome, in the page and on the
    panel. Leaving VR puts
    the desktop view back."""
    page = _open_emulated(browser, server)
    t, out = episode(server, bar)
    wait_for_choice(page)
    desktop_eye = page.evaluate("window.console_debug.camera.position.toArray()")
    _enter_vr(page)
    # The boxes (the cloud's centre) in local-floor space: ahead (-z), at table height.
    box = page.evaluate(
        "(() => { const d = window.console_debug, s = d.cloud.geometry.boundingSphere;"
        " d.world.updateWorldMatrix(true, false);"
        " return s.center.clone().applyMatrix4(d.world.matrixWorld).toArray(); })()"
    )
    assert box[2] < -0.4 and abs(box[0]) < 0.6 and 0.6 < box[1] < 1.3, box
    with_hands = page.evaluate(GREEN_DRAWN)
    page.evaluate("window.console_debug.hands.visible = false")
    without = page.evaluate(GREEN_DRAWN)
    page.evaluate("window.console_debug.hands.visible = true")
    assert with_hands > 300 and without < with_hands / 10, (with_hands, without)
    chosen = _aim_right_at(page, green_ids(page))
    # The left controller's panel says what the ray is on, as the page's tip does.
    page.wait_for_function(
        f"window.console_debug.xr.panelText()?.includes('affordance {chosen}:')", timeout=5_000
    )
    _press(page, TRIGGER)
    page.wait_for_function(
        "window.console_debug.executionPhasesSeen().includes('pre_pose')", timeout=60_000
    )
    outcome = page.locator("#log li.placed, #log li.failed, #log li.aborted")
    outcome.first.wait_for(timeout=240_000)
    text = outcome.first.inner_text()
    assert "execution" in text
    # The headset's view of it: the left controller's panel shows the log's last line.
    page.wait_for_function(
        "window.console_debug.xr.panelText()?.includes('execution')", timeout=10_000
    )
    assert "semi-autonomous" in page.evaluate("window.console_debug.xr.panelText()")
    page.click("#xr")  # Exit VR: the side panel stays above the emulator's view
    page.wait_for_function("!window.console_debug.renderer.xr.isPresenting", timeout=10_000)
    assert page.evaluate("window.console_debug.world.quaternion.w") == 1
    eye = page.evaluate("window.console_debug.camera.position.toArray()")
    assert max(abs(a - b) for a, b in zip(eye, desktop_eye, strict=True)) < 1e-6, eye
    end_episode(page, t)
    assert the_one_grasp(out, text).affordance["id"] == chosen
    assert page.errors == []
    page.close()


@pytest.mark.sim
def test_in_emulated_vr_a_clears_the_hands_and_b_aborts_a_grasp(
    browser: Any, server: ConsoleServer, bar: str
) -> None:
    """The right controller's A forgets the offered hands and the robot looks again (a fresh
    offer); B, pressed as the chosen grasp starts to run, aborts it, and the log says so. The
    cell runs at the robot's real pace, as ``affordgrasp console --sim`` does by default: as
    fast as it goes, the grasp would be over sooner than the page's frames come."""
    page = _open_emulated(browser, server)
    t, out = episode(server, bar, speed=1.0)
    wait_for_choice(page)
    _enter_vr(page)
    look = page.inner_text("#st-offer")
    _press(page, A)
    page.locator("#log li", has_text="affordances cleared").first.wait_for(timeout=30_000)
    wait_for_choice(page)
    assert page.inner_text("#st-offer") != look, "a fresh look's hands"
    _aim_right_at(page, green_ids(page))
    page.evaluate(HOLD_WHEN_RUNNING, BUTTON_ID[B])
    _press(page, TRIGGER)
    outcome = page.locator("#log li.placed, #log li.failed, #log li.aborted")
    outcome.first.wait_for(timeout=240_000)
    assert "aborted" in outcome.first.inner_text()
    _release(page, B)
    end_episode(page, t)
    result = result_of(out)
    assert [g.success for g in result.grasps] == [False]
    assert [e["kind"] for e in result.events].count("clear") == 1
    assert page.errors == []
    page.close()
