"""The alert panel in two real headless Chromium contexts: an alert appears in both, one operator
acknowledges it, the other browser sees who did, the ack is in SQLite and on the wire; a
notification then shows in both browsers' incident timeline. A robot held by a dispatch goal
shows its goal; one operator resolves the incident, the other browser sees who did, and the
backup goes back on patrol.

Needs Python playwright and a system Chromium at /usr/bin/chromium; skipped otherwise. It
never downloads browsers.
"""

from __future__ import annotations

import io
import threading
import time
from pathlib import Path

import pytest

from control_center.store import AlertStore
from shared.keys import Keys
from shared.messages import Alert, AlertAck, AlertReceipt, Notification
from shared.transport import DropCounter, put, typed_handler
from tests.control_center.test_dispatch import dispatch_a_backup

pytestmark = pytest.mark.slow
UI_WAIT_MS = 60_000
"""Bound on any wait for the page (software WebGL on a loaded 2-core box is slow); never asserted."""

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-component-update",
                 "--no-first-run", "--disable-gpu"]

sync_api = pytest.importorskip("playwright.sync_api", reason="Python playwright is not installed")
if not CHROMIUM.exists():
    pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)


def _jpeg() -> bytes:
    from PIL import Image

    out = io.BytesIO()
    Image.new("RGB", (64, 48), (255, 80, 0)).save(out, format="JPEG")
    return out.getvalue()


def test_two_browsers_see_one_acknowledgement(start_center, connect, free_port, wait_until, tmp_path):
    zenoh_port, ui_port, db = free_port(), free_port(), tmp_path / "ui.db"
    center = start_center("--mode", "peer", "--listen", f"tcp/127.0.0.1:{zenoh_port}",
                          "--ui-port", str(ui_port), "--db", str(db))
    url = center.wait_for_line("control center map:").split(": ", 1)[1].strip()
    session, keys = connect(zenoh_port), Keys()
    drops = DropCounter()
    receipts: list[AlertReceipt] = []
    acks: list[AlertAck] = []
    subs = [session.declare_subscriber(keys.alert_receipt("g1_2-1"),
                                       typed_handler(AlertReceipt, lambda _k, m: receipts.append(m), drops)),
            session.declare_subscriber(keys.alert_ack("g1_2-1"),
                                       typed_handler(AlertAck, lambda _k, m: acks.append(m), drops))]
    alert = Alert(alert_id="g1_2-1", robot_id="g1_2", stamp=time.time(), hazard="fire", severity=0.8, stage=2,
                  position=(20.0, 10.0, 0.5), summary="flames at the paint line", rgb_jpeg=_jpeg())
    stop = threading.Event()

    def send_until_receipted() -> None:  # what a robot's AlertSender does
        while not stop.is_set() and not receipts:
            put(session, keys.alert(alert.alert_id), alert)
            stop.wait(0.5)

    sender = threading.Thread(target=send_until_receipted, daemon=True)
    sender.start()
    try:
        wait_until(lambda: bool(receipts), what="the alert's receipt")
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
            try:
                pages = _open_pages(browser, url)
                for page in pages:
                    page.wait_for_function(
                        "() => ['g1_2-1', 'flames at the paint line', 'g1_2', 'open']"
                        ".every(t => document.body.innerText.includes(t))", timeout=UI_WAIT_MS)
                one, other = pages
                button = one.get_by_role("button", name="Acknowledge")
                button.click()  # no operator name yet: refused
                one.wait_for_function("() => document.body.innerText.includes('type your operator name')",
                                      timeout=UI_WAIT_MS)
                assert not acks
                _input(one, "Operator").fill("Ada Lovelace")
                _input(one, "Note").fill("crew on the way")
                button.click()
                for page in pages:
                    page.wait_for_function(
                        "() => document.body.innerText.includes('acknowledged by Ada Lovelace')", timeout=UI_WAIT_MS)
                    sync_api.expect(page.get_by_role("button", name="Acknowledge")).to_be_disabled(timeout=UI_WAIT_MS)
                # A robot's call for people shows in the incident timeline of every browser.
                put(session, keys.notify("security"), Notification(
                    robot_id="g1_2", channel="security", alert_id="g1_2-1", stamp=time.time(),
                    text="fire at the paint line, crew needed"))
                for page in pages:
                    page.wait_for_function(
                        "() => document.body.innerText.includes('g1_2 notified security: fire at the paint line')",
                        timeout=UI_WAIT_MS)
                one.screenshot(path=str(tmp_path / "alerts.png"))
            finally:
                browser.close()
    finally:
        stop.set()
        sender.join()
        for sub in subs:
            sub.undeclare()
    wait_until(lambda: bool(acks), what="the AlertAck on the wire")
    assert (acks[0].operator, acks[0].note, acks[0].incident_id) == ("Ada Lovelace", "crew on the way",
                                                                     receipts[0].incident_id)
    assert center.stop() == 0
    with AlertStore(db) as store:
        assert [(a.alert_id, a.operator, a.note, a.source) for a in store.acknowledgements()] == [
            ("g1_2-1", "Ada Lovelace", "crew on the way", "web")]
        assert store.incident(receipts[0].incident_id).acknowledged_by == "Ada Lovelace"


def test_resolving_in_one_browser_shows_in_the_other_and_frees_the_backup(
        start_center, connect, make_robot, publish_states, free_port, wait_until, tmp_path):
    zenoh_port, ui_port, db = free_port(), free_port(), tmp_path / "resolve.db"
    center = start_center("--mode", "peer", "--listen", f"tcp/127.0.0.1:{zenoh_port}",
                          "--ui-port", str(ui_port), "--db", str(db))
    url = center.wait_for_line("control center map:").split(": ", 1)[1].strip()
    session, keys = connect(zenoh_port), Keys()
    updates, sub, backup, finder = dispatch_a_backup(session, keys, make_robot, publish_states, wait_until)
    goal = backup.holding
    where = f"dispatch at ({goal.goal[0]:.1f}, {goal.goal[1]:.1f})"
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            pages = _open_pages(browser, url)
            for page in pages:  # the alert, and in the fleet table the backup's goal: kind and point
                page.wait_for_function(
                    f"() => ['stage 2 fire at the transformer', {where!r}]"
                    ".every(t => document.body.innerText.includes(t))", timeout=UI_WAIT_MS)
            one, other = pages
            _input(one, "Operator").fill("Grace Hopper")
            one.get_by_role("button", name="Resolve incident").click()
            for page in pages:
                page.wait_for_function("() => document.body.innerText.includes('resolved by Grace Hopper')",
                                       timeout=UI_WAIT_MS)
                sync_api.expect(page.get_by_role("button", name="Resolve incident")).to_be_disabled(timeout=UI_WAIT_MS)
                sync_api.expect(page.get_by_role("button", name="Acknowledge")).to_be_disabled(timeout=UI_WAIT_MS)
            # Released, the backup patrols again: its goal leaves the map in both browsers.
            wait_until(lambda: backup.holding is None and backup.task is not None, what="the backup released")
            for page in pages:
                page.wait_for_function(f"() => !document.body.innerText.includes({where!r})", timeout=UI_WAIT_MS)
            other.screenshot(path=str(tmp_path / "resolved.png"))
        finally:
            browser.close()
    sub.undeclare()
    resolved = [u for u in updates if u.status == "resolved"]
    assert [(u.incident_id, u.resolved_by) for u in resolved] == [(goal.incident_id, "Grace Hopper")]
    assert center.stop() == 0
    with AlertStore(db) as store:
        inc = store.incident(goal.incident_id)
        assert (inc.status, inc.resolved_by) == ("resolved", "Grace Hopper") and inc.resolved_at is not None
        assert [a[1:4] for a in store.operator_actions()] == [("Grace Hopper", "resolve", goal.incident_id)]
        assert [a.detail.get("reason") for a in store.actions(goal.incident_id)] == [None, "incident resolved"]


def _open_pages(browser, url: str, n: int = 2) -> list:
    """`n` operators: each a browser context of its own with the map loaded."""
    pages = []
    for _ in range(n):
        page = browser.new_context(viewport={"width": 1000, "height": 800}).new_page()
        page.set_default_timeout(UI_WAIT_MS)  # clicks too
        page.goto(url, wait_until="load", timeout=UI_WAIT_MS)
        pages.append(page)
    return pages


def _input(page, label: str):
    """The text input viser lays out after the label `label` (viser does not link the two)."""
    return page.locator(f"xpath=//*[normalize-space(text())='{label}']/following::input[1]")
