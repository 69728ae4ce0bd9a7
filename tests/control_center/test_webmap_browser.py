"""The web map in a real headless Chromium: it loads, draws, lists the fleet, and shows a
robot's camera when an operator picks it.

Needs Python playwright and a system Chromium at /usr/bin/chromium (`pip install playwright`,
`apt-get install chromium`); skipped otherwise. It never downloads browsers.
"""

from __future__ import annotations

import contextlib
import shutil
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from shared.keys import Keys
from shared.messages import CheckpointVisit
from shared.transport import put
from tests.support.frames import plain_rgbd

pytestmark = pytest.mark.slow

CHROMIUM = Path("/usr/bin/chromium")
DOCS_SCREENSHOT = Path(__file__).resolve().parents[2] / "docs" / "img" / "webmap.png"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-component-update",
                 "--no-first-run", "--disable-gpu"]

sync_api = pytest.importorskip("playwright.sync_api", reason="Python playwright is not installed")
if not CHROMIUM.exists():
    pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)


@contextlib.contextmanager
def every_tenth_of_a_second(step: Callable[[], None]) -> Iterator[None]:
    """Call `step` every 0.1 s in a thread while the block runs."""
    stop = threading.Event()

    def loop() -> None:
        while not stop.is_set():
            step()
            stop.wait(0.1)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


@contextlib.contextmanager
def map_page(url: str) -> Iterator[sync_api.Page]:
    """A headless Chromium page on the map, loaded; the browser closes after the block."""
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1600, "height": 900})
            page.goto(url, wait_until="load", timeout=30_000)
            yield page
        finally:
            browser.close()


def test_map_shows_the_plant_and_the_fleet(start_center, connect, make_robot, free_port, tmp_path):
    zenoh_port, ui_port = free_port(), free_port()
    center = start_center("--mode", "peer", "--listen", f"tcp/127.0.0.1:{zenoh_port}",
                          "--ui-port", str(ui_port))
    url = center.wait_for_line("control center map:").split(": ", 1)[1].strip()
    assert url == f"http://127.0.0.1:{ui_port}"

    session, keys = connect(zenoh_port), Keys()
    robots = [
        make_robot(session, keys, "g1_0", (10.0, 4.5), path=((10.0, 4.5), (16.5, 4.5), (18.5, 7.0),
                                                             (18.5, 12.5))),
        make_robot(session, keys, "g1_1", (46.0, 18.0), mode="charging", yaw=3.14),
        make_robot(session, keys, "g1_2", (40.5, 22.0), yaw=1.57,
                   path=((40.5, 22.0), (40.5, 26.5), (38.0, 28.5))),
    ]

    def publish() -> None:
        for r in robots:
            r.publish_state(time.time())
        put(session, keys.checkpoint("g1_0"),
            CheckpointVisit(robot_id="g1_0", checkpoint_id="cp_prod_sw", stamp=time.time() - 30))

    with every_tenth_of_a_second(publish), map_page(url) as page:
        page.wait_for_selector("canvas", state="attached", timeout=30_000)
        # The fleet panel lists each robot with its mode once the tasks are out.
        page.wait_for_function(
            "() => ['g1_0', 'g1_1', 'g1_2', 'patrol', 'charging', 'patrol-']"
            ".every(t => document.body.innerText.includes(t))", timeout=30_000)
        # Headless Chromium renders WebGL in software, and viser says so in a toast.
        for close in page.locator(".mantine-Notification-closeButton").all():
            close.click()
        page.wait_for_timeout(1500)  # let the renderer settle before the picture
        shot = tmp_path / "webmap.png"
        page.screenshot(path=str(shot))
        text = page.inner_text("body")
    assert page_has_table_row(text, "g1_0", "patrol")
    assert page_has_table_row(text, "g1_1", "charging")
    assert page_has_table_row(text, "g1_2", "patrol")
    assert shot.stat().st_size > 10_000
    if not DOCS_SCREENSHOT.exists():  # the docs' picture, taken once
        DOCS_SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(shot, DOCS_SCREENSHOT)
    assert center.stop() == 0


def page_has_table_row(text: str, robot_id: str, mode: str) -> bool:
    """True if one line of the page's text names both the robot and its mode."""
    return any(robot_id in line and mode in line for line in text.splitlines())


def test_an_operator_watches_a_robots_camera_on_demand(start_center, connect, make_robot, free_port, wait_until):
    """The center takes in no video until an operator picks a robot in the map's camera panel;
    then its thumbnail shows, and picking none ends the subscription."""
    zenoh_port, ui_port = free_port(), free_port()
    center = start_center("--mode", "peer", "--listen", f"tcp/127.0.0.1:{zenoh_port}", "--ui-port", str(ui_port))
    url = center.wait_for_line("control center map:").split(": ", 1)[1].strip()
    session, keys = connect(zenoh_port), Keys()
    robot = make_robot(session, keys, "g1_0", (10.0, 4.5))
    camera = session.declare_publisher(keys.sensor("g1_0", "rgbd"))
    frame = plain_rgbd("g1_0", (40, 200, 40), size=(640, 480))

    def publish() -> None:
        robot.publish_state(time.time())
        camera.put(frame)

    with every_tenth_of_a_second(publish), map_page(url) as page:
        page.wait_for_function("() => document.body.innerText.includes('g1_0')", timeout=30_000)
        assert not camera.matching_status.matching  # no video taken in yet
        page.get_by_text("Robot camera", exact=True).click()  # the folder opens
        choice = page.locator("xpath=//*[normalize-space(text())='Robot']/following::input[1]")
        choice.click()
        page.get_by_role("option", name="g1_0", exact=True).click()
        page.wait_for_function("() => document.body.innerText.includes('g1_0 · frame at')", timeout=30_000)
        widths = page.locator("img").evaluate_all("imgs => imgs.map(i => i.naturalWidth)")
        assert 320 in widths, widths  # the thumbnail, scaled down from 640
        assert camera.matching_status.matching
        choice.click()
        page.get_by_role("option", name="none", exact=True).click()
        wait_until(lambda: not camera.matching_status.matching, what="the subscription gone with the pick")
    assert center.stop() == 0
