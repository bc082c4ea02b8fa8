"""The leaderboard page in a real headless Chromium, driven over the DevTools protocol (pipe transport).

Checks what a person would see: the page loads from file:// with no console error and no network
request, clicking a column header reorders the rows, an entry named ``<script>alert(1)</script>``
shows as text and runs nothing, and a screenshot is taken. Skips with a reason where no Chromium
is installed (Debian: ``apt-get install -y chromium``; set LLMRG_CHROMIUM to use another binary).
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from test_leaderboard_render import SCRIPT_NAME, write_fake_board

from leaderboard import build

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-dev-shm-usage",
    "--remote-debugging-pipe",
]


def chromium_binary() -> str:
    configured = os.environ.get("LLMRG_CHROMIUM")
    if configured:
        return configured
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        found = shutil.which(name)
        if found:
            return found
    pytest.skip("no Chromium found (install Debian's chromium: apt-get install -y chromium; or set LLMRG_CHROMIUM)")


class DevTools:
    """A minimal Chrome DevTools Protocol client over --remote-debugging-pipe (fd 3 in, fd 4 out)."""

    def __init__(self, binary: str, profile: Path) -> None:
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()
        child_in = os.dup(to_chrome_r)
        child_out = os.dup(from_chrome_w)

        def wire() -> None:  # runs in the child: the pipe transport needs exactly fds 3 and 4
            os.dup2(child_in, 3)
            os.dup2(child_out, 4)

        self.process = subprocess.Popen(
            [binary, *FLAGS, f"--user-data-dir={profile}", "about:blank"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            preexec_fn=wire,
            pass_fds=(3, 4, child_in, child_out),
            close_fds=True,
        )
        for fd in (to_chrome_r, from_chrome_w, child_in, child_out):
            os.close(fd)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []

    def _read_message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError("no answer from Chromium")
            ready, _, _ = select.select([self._from_chrome], [], [], remaining)
            if ready:
                chunk = os.read(self._from_chrome, 1 << 16)
                if not chunk:
                    stderr = self.process.stderr.read().decode(errors="replace") if self.process.stderr else ""
                    raise RuntimeError(f"Chromium closed the DevTools pipe: {stderr[-2000:]}")
                self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: dict[str, Any] | None = None, session: str | None = None, timeout=30.0):
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self._to_chrome, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_for(self, method: str, timeout: float = 30.0) -> dict[str, Any]:
        for event in self.events:
            if event.get("method") == method:
                return event
        deadline = time.monotonic() + timeout
        while True:
            event = self._read_message(deadline)
            self.events.append(event)
            if event.get("method") == method:
                return event

    def evaluate(self, session: str, expression: str) -> Any:
        result = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True}, session)
        if "exceptionDetails" in result:
            raise AssertionError(f"page script failed: {result['exceptionDetails']}")
        return result["result"].get("value")

    def close(self) -> None:
        try:
            self.call("Browser.close", timeout=5)
        except Exception:
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        for fd in (self._to_chrome, self._from_chrome):
            try:
                os.close(fd)
            except OSError:
                pass


@pytest.fixture()
def browser(tmp_path: Path):
    devtools = DevTools(chromium_binary(), tmp_path / "profile")
    try:
        yield devtools
    finally:
        devtools.close()


def _rows(devtools: DevTools, session: str, table_id: str) -> list[str]:
    return devtools.evaluate(
        session,
        f"Array.from(document.querySelectorAll('#{table_id} tbody.rescored tr'))"
        ".map(r => r.getAttribute('data-entry'))",
    )


def _click(devtools: DevTools, session: str, selector: str) -> None:
    box = devtools.evaluate(
        session,
        f"(() => {{ const e = document.querySelector({json.dumps(selector)}); e.scrollIntoView({{block: 'center'}});"
        " const r = e.getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2]; })()",
    )
    for kind in ("mousePressed", "mouseReleased"):
        devtools.call(
            "Input.dispatchMouseEvent",
            {"type": kind, "x": box[0], "y": box[1], "button": "left", "clickCount": 1},
            session,
        )


def test_page_in_headless_chromium(browser: DevTools, tmp_path: Path) -> None:
    board = write_fake_board(tmp_path)
    index = build(board, tmp_path / "site").index
    url = index.resolve().as_uri()

    target = browser.call("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = browser.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
    for domain in ("Runtime", "Log", "Network", "Page"):
        browser.call(f"{domain}.enable", session=session)
    browser.call(
        "Emulation.setDeviceMetricsOverride",
        {"width": 1280, "height": 1400, "deviceScaleFactor": 1, "mobile": False},
        session,
    )
    browser.call("Page.navigate", {"url": url}, session)
    browser.wait_for("Page.loadEventFired")

    # The injected names are text, and nothing they contain ran.
    body_text = browser.evaluate(session, "document.body.innerText")
    assert SCRIPT_NAME in body_text
    assert browser.evaluate(session, "document.title") == "Toy <board> & co"
    assert browser.evaluate(session, "document.scripts.length") == 1
    assert browser.evaluate(session, "document.querySelectorAll('img').length") == 0

    # Clicking a header sorts the rows (Method: alphabetical; again: reversed).
    table = "t-toy-test"
    before = _rows(browser, session, table)
    assert before == ["alpha", "beta", "gamma", "evil"]  # by rank
    _click(browser, session, f"#{table} thead th:nth-child(2)")
    by_name = _rows(browser, session, table)
    assert by_name == ["evil", "gamma", "alpha", "beta"]  # "<script…", "a_b…", "Alpha", "x | y…"
    assert browser.evaluate(session, f"document.querySelector('#{table} thead th:nth-child(2)').ariaSort") == (
        "ascending"
    )
    _click(browser, session, f"#{table} thead th:nth-child(2)")
    assert _rows(browser, session, table) == list(reversed(by_name))
    _click(browser, session, f"#{table} thead th:nth-child(3)")  # Acc@0.5, numbers sort highest first
    assert _rows(browser, session, table) == ["alpha", "beta", "gamma", "evil"]
    reported = browser.evaluate(
        session, "Array.from(document.querySelectorAll('#r-toy-test tbody.reported tr')).map(r => r.dataset.entry)"
    )
    assert reported == ["published-co", "paper-method"]  # reported rows: their own table, untouched

    browser.evaluate(session, "window.scrollTo(0, 0)")
    shot = browser.call("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": False}, session)
    png = base64.b64decode(shot["data"])
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    (tmp_path / "leaderboard.png").write_bytes(png)
    keep = os.environ.get("LLMRG_SCREENSHOT_DIR")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        (Path(keep) / "leaderboard.png").write_bytes(png)

    events = browser.events
    dialogs = [e for e in events if e.get("method") == "Page.javascriptDialogOpening"]
    assert not dialogs, dialogs
    errors = [
        e
        for e in events
        if e.get("method") == "Runtime.exceptionThrown"
        or (e.get("method") == "Runtime.consoleAPICalled" and e["params"].get("type") in ("error", "assert"))
        or (e.get("method") == "Log.entryAdded" and e["params"]["entry"].get("level") == "error")
    ]
    assert not errors, errors
    requests = [e["params"]["request"]["url"] for e in events if e.get("method") == "Network.requestWillBeSent"]
    assert all(u == url or u.startswith("data:") for u in requests), requests


LAYOUT = """(() => {
  const page = document.documentElement.scrollWidth, win = window.innerWidth;
  const tables = Array.from(document.querySelectorAll('table')).map(t => {
    const box = t.parentElement, r = t.getBoundingClientRect(), b = box.getBoundingClientRect();
    const heads = Array.from(t.tHead.rows[0].cells).map(c => c.textContent.trim());
    return {id: t.id, width: r.width, boxRight: b.right, boxScrolls: getComputedStyle(box).overflowX === 'auto',
            fits: box.scrollWidth <= box.clientWidth + 1, heads: heads};
  });
  return {page: page, win: win, tables: tables};
})()"""


def _layout(devtools: DevTools, session: str, url: str, width: int) -> dict[str, Any]:
    devtools.call(
        "Emulation.setDeviceMetricsOverride",
        {"width": width, "height": 900, "deviceScaleFactor": 1, "mobile": width < 600},
        session,
    )
    devtools.events.clear()
    devtools.call("Page.navigate", {"url": url}, session)
    devtools.wait_for("Page.loadEventFired")
    return devtools.evaluate(session, LAYOUT)


def _check_widths(devtools: DevTools, index: Path, shots: Path | None = None) -> dict[int, dict[str, Any]]:
    """At 1,400 and 1,024 px every table fits the window (all columns visible); at 390 px the page never
    scrolls sideways and each wider table scrolls inside its own box."""
    target = devtools.call("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = devtools.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
    devtools.call("Page.enable", session=session)
    seen = {}
    for width in (1400, 1024, 390):
        layout = _layout(devtools, session, index.resolve().as_uri(), width)
        seen[width] = layout
        assert layout["page"] <= layout["win"], (width, layout["page"])  # the page itself never overflows
        for table in layout["tables"]:
            assert table["boxScrolls"], table  # every table in its own scrolling box
            assert table["boxRight"] <= width + 0.5, (width, table)
            if width >= 1024:
                assert table["fits"], (width, table["id"], table["width"])  # every column on screen
    return seen


def test_page_widths_on_a_toy_board(browser: DevTools, tmp_path: Path) -> None:
    index = build(write_fake_board(tmp_path), tmp_path / "site").index
    seen = _check_widths(browser, index)
    narrow = {t["id"]: t for t in seen[390]["tables"]}
    assert not narrow["t-toy-test"]["fits"]  # wider than a phone: it scrolls in its box, the page does not


def test_real_talk2car_page_widths(browser: DevTools, tmp_path: Path, shared_data: Path) -> None:
    from leaderboard import build_talk2car

    result = build_talk2car(tmp_path / "site", shared_data=shared_data, n_boot=50)
    seen = _check_widths(browser, result.index)
    tables = {t["id"]: t for t in seen[1024]["tables"]}
    # The Rule column (IoU > 0.5 against IoU >= 0.5) is drawn in both blocks and on screen at 1,024 px.
    assert "Rule" in tables["t-talk2car-test"]["heads"] and "Rule" in tables["r-talk2car-test"]["heads"]
    # Columns empty for every row of a block are not drawn: published numbers have no CI, rank, n or AP.
    assert tables["r-talk2car-test"]["heads"] == ["Method", "Acc@0.5", "Rule", "Source"]
    assert "Source" not in tables["t-talk2car-test"]["heads"] and "95 % CI" in tables["t-talk2car-test"]["heads"]
