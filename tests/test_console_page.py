"""The console's page in a real browser: Debian's headless Chromium (WebGL through SwiftShader)
driven by Playwright, against a real console server on a free loopback port and (marked sim)
the simulated cell behind it. What the canvas shows is checked by its pixels."""

from __future__ import annotations

import os
from typing import Any

import pytest

from _browser import (
    COUNT_DRAWN,
    TOKEN,
    clickable_green,
    end_episode,
    episode,
    open_page,
    wait_for_choice,
)
from affordgrasp.console import ConsoleServer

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


def test_the_page_connects_and_reconnects_when_the_link_drops(
    browser: Any, server: ConsoleServer
) -> None:
    """The page loads three.js through its import map, draws (the floor's grid) and says
    it is connected; a dropped websocket is reopened by itself."""
    page = open_page(browser, server)
    page.wait_for_function("document.getElementById('st-link').textContent === 'connected'")
    assert page.inner_text("#st-mode") == "semi-autonomous"
    assert page.evaluate(COUNT_DRAWN) > 0
    page.evaluate("window.console_debug.link().close()")
    page.wait_for_function("document.getElementById('st-link').textContent === 'reconnecting'")
    page.wait_for_function(
        "document.getElementById('st-link').textContent === 'connected'", timeout=10_000
    )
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
        "document.getElementById('st-phase').textContent.includes('(')", timeout=60_000
    )
    shot = os.environ.get("AFFORDGRASP_CONSOLE_SCREENSHOT")
    if shot:  # docs/console.png: the page during a grasp
        page.screenshot(path=shot)
    outcome = page.locator("#log li.placed, #log li.failed, #log li.aborted")
    outcome.first.wait_for(timeout=240_000)
    text = outcome.first.inner_text()
    assert "execution" in text
    end_episode(page, t)
    (result,) = out
    assert not isinstance(result, BaseException), result
    assert result.grasp_executions == 1
    assert result.grasps[0].affordance["id"] == chosen
    assert result.grasps[0].success == ("placed" in text)
    assert page.errors == []
    page.close()


@pytest.mark.sim
def test_the_abort_button_stops_a_running_grasp(
    browser: Any, server: ConsoleServer, bar: str
) -> None:
    """Abort pressed while the arm moves ends the execution as aborted, and the log says so."""
    page = open_page(browser, server)
    t, out = episode(server, bar)
    wait_for_choice(page)
    _, at = clickable_green(page)
    page.mouse.click(at["x"], at["y"])
    page.wait_for_function(
        "document.getElementById('st-phase').textContent.includes('(')", timeout=60_000
    )
    page.click("#abort")
    page.locator("#log li.aborted").first.wait_for(timeout=240_000)
    end_episode(page, t)
    (result,) = out
    assert not isinstance(result, BaseException), result
    assert [g.success for g in result.grasps] == [False]
    assert page.errors == []
    page.close()
