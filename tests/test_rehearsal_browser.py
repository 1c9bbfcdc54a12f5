"""A rehearsal in a real browser (Debian's headless Chromium via Playwright, as
test_viewer_browser.py): steer the stage by keys and the field by a slider, hand over to the
autopilot, and see the target reached, the wall force, and the plots move in the page; take
back by key, the sliders starting from the autopilot's last field. The screenshot is kept
under test-artifacts/."""

from __future__ import annotations

import math
import re
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from playwright.sync_api import Locator, Page, sync_playwright
from test_rehearsal import artery_rehearsal
from test_viewer_app import free_port, wait_until
from test_viewer_browser import CHROMIUM, FLAGS, PANEL_LEFT, open_viewer

from twin.navigation.replay import load_recording
from twin.paths import REPO
from twin.scenario.schema import load_scenario
from twin.viewer import Viewer, from_scenario
from twin.viewer.rehearsal_panel import REACHED, TO_AUTOPILOT, TO_PERSON

SCREENSHOT = REPO / "test-artifacts" / "viewer_rehearsal.png"


@pytest.fixture
def viewer(tmp_path: Path) -> Iterator[Viewer]:
    assert CHROMIUM.exists(), "no /usr/bin/chromium: run tools/setup.sh"
    # Long enough not to end while the page is slow: at 4× the 120 s it had were spent in the
    # 30 s a slow machine's Chromium took to steer, and the stage then never reached -42 mm.
    session = from_scenario(load_scenario(artery_rehearsal(tmp_path, 1200)))
    # paused until the page plays it; at 4× real time (flat out it would end unwatched)
    viewer = Viewer(session, port=free_port(), speed=4.0, running=False)
    yield viewer
    viewer.close()


def box(page: Page, label: str) -> Locator:
    """A slider's number box. viser breaks labels after an underscore (<wbr>): the label is
    matched by what it holds, not its exact text."""
    return page.locator(f"div:has(> div > p > label:has-text('{label}'))").locator(
        "input[inputmode='decimal']"
    )


def number(page: Page, label: str) -> float:
    """The value a slider's number box shows in the page."""
    return float(box(page, label).input_value())


def force_shown(page: Page) -> tuple[float, str]:
    element = page.locator(".twin-wall-force")
    text = element.inner_text()
    found = re.search(r"wall force ([0-9.]+) N", text)
    assert found, text
    return float(found.group(1)), element.get_attribute("data-above") or ""


def test_a_rehearsal_in_the_browser(viewer: Viewer, tmp_path: Path) -> None:
    r = viewer.session.rehearsal
    assert r is not None
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS)
        try:
            page = open_viewer(browser, viewer)
            page.get_by_text("steering by hand").wait_for(timeout=30_000)
            assert page.get_by_text("stage +1 mm (insert)", exact=False).first.is_visible()
            page.get_by_role("button", name="play", exact=True).click()
            wait_until(lambda: viewer.snapshot.running, what="played from the page")

            # The stage by keys (listed on the page): three presses of T, 1 mm each.
            page.mouse.click(PANEL_LEFT // 2, 700)  # the 3D view has the focus, not a field
            for _ in range(3):
                page.keyboard.press("t")
            wait_until(lambda: abs(r.controller.steering.stage + 0.042) < 1e-9, what="T × 3")
            wait_until(lambda: number(page, "stage p (mm)") == -42.0, what="the slider shows it")
            wait_until(
                lambda: abs(viewer.snapshot.truth.stage_position + 0.042) < 2e-4,
                what="the stage at -42 mm in the sim",
            )
            # The field by its slider's box: θ_y −10°.
            theta_y = box(page, "field θ_y (deg)")
            theta_y.fill("-10")
            theta_y.press("Enter")
            wait_until(
                lambda: math.isclose(r.controller.steering.angles[0], math.radians(-10)),
                what="θ_y from the page",
            )
            field = lambda: viewer.snapshot.command.field  # noqa: E731
            wait_until(
                lambda: math.degrees(math.atan2(-field()[2], field()[0])) < -9, what="the field"
            )
            stage_plot = page.locator(".uplot", has_text="stage p (mm)")
            stage_plot.scroll_into_view_if_needed()
            before_plot = stage_plot.screenshot()

            # Hand over to the autopilot; it reaches the first target (internal_end).
            page.get_by_role("button", name=TO_AUTOPILOT).click()
            wait_until(lambda: r.controller.mode == "autopilot", what="the autopilot steers")
            page.get_by_role("button", name=TO_PERSON).wait_for(timeout=10_000)
            forces = []
            deadline = time.monotonic() + 90
            while not r.targets.states[0].reached:
                assert time.monotonic() < deadline, "the autopilot did not reach internal_end"
                forces.append(force_shown(page))
                time.sleep(0.5)
            page.get_by_text(re.compile(r"internal_end.*reached at")).wait_for(timeout=10_000)
            panel = viewer.controls.rehearsal
            wait_until(
                lambda: (
                    tuple(panel._targets[0].color) == REACHED
                    and panel._labels[0].text == "internal_end ✔ reached"
                ),
                what="the reached target drawn green and labelled",
            )
            assert tuple(panel._targets[1].color) != REACHED  # external_end: not yet
            # The wall force the page showed followed the contact: it changed as the tube
            # went in and touched (whether it touched by the hand-over depends on how long the
            # page took: 4 mN at the first sample on a slow machine), each within the 0.5 N
            # limit (green) as the autopilot keeps it.
            shown = [f for f, _ in forces]
            assert max(shown) > 0.0 and len(set(shown)) > 1, forces
            assert all(above == ("true" if f > 0.5 else "false") for f, above in forces)
            after_plot = stage_plot.screenshot()
            assert before_plot != after_plot, "the stage plot stood still"
            page.screenshot(path=SCREENSHOT)

            # Take back by key: the sliders start from the autopilot's last field.
            page.mouse.click(PANEL_LEFT // 2, 700)
            page.keyboard.press("p")
            wait_until(lambda: r.controller.mode == "manual", what="steering by hand again")
            angles = np.degrees(r.controller.steering.angles)
            wait_until(
                lambda: (
                    abs(number(page, "field θ_y (deg)") - angles[0]) <= 0.05
                    and abs(number(page, "field θ_z (deg)") - angles[1]) <= 0.05
                ),
                what="the sliders at the autopilot's last field",
            )
            assert abs(angles[0] + 10) > 1, "the autopilot had turned the field"

            # Save the recording from the page.
            saved = tmp_path / "from_the_page.json"
            name = page.locator("div:has(> div > p > label:text-is('recording file'))")
            name.locator("input").fill(str(saved))
            name.locator("input").press("Enter")
            page.get_by_role("button", name="save recording").click()
            page.get_by_text(re.compile(r"saved \d+ ticks")).wait_for(timeout=30_000)
            assert load_recording(saved).rows[0, 0] == 0.0
        finally:
            browser.close()
