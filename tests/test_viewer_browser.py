"""The viewer end to end in a real browser: Debian's headless Chromium (tools/setup.sh installs
it), driven by Playwright. The screenshot is kept under test-artifacts/ for a person to see."""

from __future__ import annotations

import os
import signal
import subprocess
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from playwright.sync_api import Browser, Locator, Page, sync_playwright
from test_viewer_app import artery_push_with_camera, drawn, free_port, wait_until

from twin.paths import REPO
from twin.viewer import Viewer, free_steering

CHROMIUM = Path("/usr/bin/chromium")
# WebGL comes from SwiftShader (Chromium's CPU renderer) with the GPU disabled; the rest keeps
# a sandboxed headless browser from reaching for the network.
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
SCREENSHOT = REPO / "test-artifacts" / "viewer.png"  # the artery phantom scenario
TIP_CAMERA_SHOT = REPO / "test-artifacts" / "viewer_tip_camera.png"  # its panel image
STEERING_SCREENSHOT = REPO / "test-artifacts" / "viewer_free_steering.png"
VIEWPORT = {"width": 1280, "height": 800}
PANEL_LEFT = 940  # px: the GUI panel's left edge at this viewport; the 3D canvas lies left


@pytest.fixture
def viewer() -> Iterator[Viewer]:
    assert CHROMIUM.exists(), "no /usr/bin/chromium: run tools/setup.sh"
    viewer = Viewer(free_steering("long", "vertical"), port=free_port())
    yield viewer
    viewer.close()


def slider_thumb(page: Page, label: str):
    target = page.locator("label", has_text=label).get_attribute("for")
    return page.locator(f'[id="{target}"]'), page.locator(f'[id="{target}"] [role="slider"]')


def row(page: Page, label: str):
    """The GUI row of the control labelled `label`."""
    return page.locator(f"div:has(> div > p > label:text-is('{label}'))")


def canvas(page: Page, path: Path) -> np.ndarray:
    """A screenshot kept at `path`, cut to the 3D canvas: (h, w, 3) uint8."""
    path.parent.mkdir(exist_ok=True)
    page.screenshot(path=path)
    return iio.imread(path)[:, :PANEL_LEFT, :3]


def tip_camera_image(image: Locator, path: Path) -> np.ndarray:
    """The panel's tip-camera image as the page shows it, kept at `path`: (h, w, 3) uint8."""
    path.parent.mkdir(exist_ok=True)
    image.screenshot(path=path)
    return iio.imread(path)[..., :3]


def phantom_pixels(image: np.ndarray) -> int:
    """Pixels of the phantom's flesh colour (rgba 0.85 0.45 0.42 in the model), lit or
    shaded: red well above green and blue, green and blue alike; apart from the magnets'
    dark red and the coils' thin rings, which are few."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return int(np.count_nonzero((r > 120) & (r - g > 40) & (abs(g - b) < 25) & (g > 50)))


def open_viewer(browser: Browser, viewer: Viewer) -> Page:
    """A new tab on the viewer, connected, with the notice about CPU WebGL dismissed."""
    page = browser.new_page(viewport=VIEWPORT)
    page.goto(viewer.url)
    page.get_by_text("Connected", exact=True).wait_for(timeout=30_000)
    notice = page.locator(".mantine-Notification-root", has_text="Software WebGL")
    if notice.count():
        notice.locator("button").click()  # Chromium's CPU WebGL: expected here
    return page


def test_a_browser_steers_the_tip_and_tabs_come_and_go(viewer: Viewer, tmp_path: Path) -> None:
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS)
        try:
            page = open_viewer(browser, viewer)
            wait_until(lambda: len(viewer.server.get_clients()) == 1, what="the tab connected")

            # The mouse alone: drag the tilt slider's thumb a quarter of the way (45°).
            before = viewer.snapshot.truth.tip_position
            track, thumb = slider_thumb(page, "tilt off base axis (deg)")
            box, grip = track.bounding_box(), thumb.bounding_box()
            page.mouse.move(grip["x"] + grip["width"] / 2, grip["y"] + grip["height"] / 2)
            page.mouse.down()
            page.mouse.move(box["x"] + 0.25 * box["width"], grip["y"] + grip["height"] / 2, steps=8)
            page.mouse.up()
            wait_until(lambda: viewer.controls.tilt.value > 20, what="the tilt from the page")
            moved = lambda: np.linalg.norm(viewer.snapshot.truth.tip_position - before) > 5e-3  # noqa: E731
            wait_until(moved, what="the tip to move in the sim")
            # The keyboard: type an azimuth of 90° (towards the base frame's z, world +x).
            azimuth = row(page, "azimuth about it (deg)").locator("input[inputmode='decimal']")
            azimuth.fill("90")
            azimuth.press("Enter")
            wait_until(lambda: viewer.controls.azimuth.value == 90, what="the azimuth")
            wait_until(lambda: viewer.snapshot.truth.tip_position[0] > 5e-3, what="tip to +x")

            time.sleep(1.5)  # a trace behind the tip, then the picture
            free = canvas(page, STEERING_SCREENSHOT)
            colours = np.unique(free.reshape(-1, 3), axis=0)
            assert len(colours) > 200, "the 3D canvas looks blank"

            # A phantom scenario: the phantom is the compiled model's own geoms, drawn, and
            # the tip camera's live image in the panel.
            # Paused for each look: Chromium's CPU WebGL takes ~5 s to screenshot this page, and
            # the stage's push ends at 8.5 s of sim time.
            viewer.load(artery_push_with_camera(tmp_path), running=False)
            wait_until(lambda: drawn(viewer), what="the artery scene drawn")
            time.sleep(3.0)  # the browser has taken the phantom's mesh
            viewer.play()
            wait_until(lambda: viewer.snapshot.time > 2.0, what="the stage pushing (from 1.5 s)")
            viewer.pause()
            label = page.get_by_text("tip camera: 200×200", exact=False)
            image = label.locator("xpath=following-sibling::div//img")
            image.scroll_into_view_if_needed()
            first = tip_camera_image(image, tmp_path / "first.png")
            pushed = viewer.snapshot.time + 1.0  # 10 mm further in, however slow the machine
            viewer.play()
            wait_until(lambda: viewer.snapshot.time > pushed, timeout=60, what="1 s simulated")
            viewer.pause()

            def changed() -> bool:
                # a loaded machine delivers the newest frame late: look again until it is there
                seen = tip_camera_image(image, TIP_CAMERA_SHOT)
                assert len(np.unique(seen.reshape(-1, 3), axis=0)) > 100, "no camera image"
                return bool(np.abs(seen.astype(int) - first).mean() > 1.0)

            wait_until(changed, timeout=30, what="the camera image to follow the push")
            shown = canvas(page, SCREENSHOT)
            # Measured: ~5400 more than the free-steering picture, whose coils' rings and
            # stop colours hold ~23000 such pixels.
            assert phantom_pixels(shown) - phantom_pixels(free) > 2000, "no phantom to be seen"
            viewer.play()

            # Another manipulator from its dropdown: the loop and the scene are rebuilt.
            row(page, "manipulator").locator("input[role='combobox']").click()
            page.get_by_role("option", name="short", exact=True).click()
            wait_until(lambda: viewer.session.design.name == "short", what="the short tube")
            wait_until(
                lambda: viewer.snapshot.session.design.name == "short" and drawn(viewer),
                what="the short tube drawn",
            )
            bodies = viewer.server.scene.get_handle_by_name("/tube/bodies")
            assert bodies.batched_positions.shape[0] == 2 * 9 + 1 + 2

            # A second tab sees the same sim; closing the first disturbs neither.
            second = open_viewer(browser, viewer)
            wait_until(lambda: len(viewer.server.get_clients()) == 2, what="two tabs")
            page.close()
            wait_until(lambda: len(viewer.server.get_clients()) == 1, what="one tab left")
            t0 = viewer.snapshot.time
            wait_until(lambda: viewer.snapshot.time > t0 + 0.5, what="the sim running on")
            assert second.get_by_text("Connected", exact=True).is_visible()
        finally:
            browser.close()


def test_killing_the_browser_mid_session_leaves_the_sim_running(
    viewer: Viewer, tmp_path: Path
) -> None:
    browser = subprocess.Popen(
        [str(CHROMIUM), "--headless", *FLAGS, f"--user-data-dir={tmp_path}", viewer.url],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the kill takes its children too
    )
    try:
        wait_until(lambda: len(viewer.server.get_clients()) == 1, 60, "the browser connected")
    finally:
        os.killpg(browser.pid, signal.SIGKILL)
        browser.wait()
    wait_until(lambda: not viewer.server.get_clients(), what="the server to notice")
    t0 = viewer.snapshot.time
    wait_until(lambda: viewer.snapshot.time > t0 + 0.5, what="the sim running on")
    assert all(thread.is_alive() for thread in viewer._threads)
    with urllib.request.urlopen(viewer.url, timeout=10) as page:
        assert page.status == 200
