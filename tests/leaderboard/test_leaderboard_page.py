"""The leaderboard page in headless Chromium through selenium, at 1440, 1024 and 390 px, checked with axe-core.

At every width: axe-core finds no violation; every chart label the reader sees renders at 10 px or more
(its font size times the SVG's scale on screen) and lies inside its chart; a table that does not fit its
box says so (a visible "scroll sideways" line, a shade at the edge with more columns), and a table that
fits says nothing. Needs Debian's ``chromium`` and ``chromium-driver`` (or LLMRG_CHROMIUM and
LLMRG_CHROMEDRIVER), selenium (the [test] extra) and axe-core's ``axe.min.js`` from npm
(``npm install --prefix .cache/npm axe-core@4``, as .ci/run does; or LLMRG_AXE). Each test skips with a
reason where one is missing, and fails instead when LLMRG_REQUIRE_BROWSER=1 (set by .ci/run).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from chromium_flags import CHROMIUM_FLAGS
from test_leaderboard_render import write_fake_board

from leaderboard import build

REPO = Path(__file__).resolve().parents[2]
AXE = REPO / ".cache" / "npm" / "node_modules" / "axe-core" / "axe.min.js"
WIDTHS = (1440, 1024, 390)
MIN_LABEL_PX = 10.0
FLAGS = CHROMIUM_FLAGS


def _missing(reason: str) -> None:
    if os.environ.get("LLMRG_REQUIRE_BROWSER") == "1":
        pytest.fail(f"LLMRG_REQUIRE_BROWSER=1 but {reason}")
    pytest.skip(reason)


def _found(variable: str, names: tuple[str, ...], install: str) -> str:
    configured = os.environ.get(variable)
    if configured:
        return configured
    for name in names:
        path = shutil.which(name)
        if path:
            return path
    _missing(f"no {names[0]} found ({install}; or set {variable})")
    raise AssertionError("unreachable")


@pytest.fixture(scope="module")
def axe_source() -> str:
    path = Path(os.environ.get("LLMRG_AXE", AXE))
    if not path.is_file():
        _missing(f"axe-core is absent: {path} (npm install --prefix .cache/npm axe-core@4)")
    return path.read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def driver(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        _missing("selenium is not installed (it is in the [test] extra)")
    binary = _found("LLMRG_CHROMIUM", ("chromium", "chromium-browser"), "apt-get install -y chromium")
    chromedriver = _found("LLMRG_CHROMEDRIVER", ("chromedriver",), "apt-get install -y chromium-driver")
    options = webdriver.ChromeOptions()
    options.binary_location = binary
    for flag in FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}")
    browser = webdriver.Chrome(options=options, service=Service(executable_path=chromedriver))
    try:
        yield browser
    finally:
        browser.quit()


def _open(browser: Any, url: str, width: int) -> None:
    metrics = {"width": width, "height": 900, "deviceScaleFactor": 1, "mobile": width < 600}
    browser.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", metrics)
    browser.get(url)


def _axe_violations(browser: Any, axe_source: str) -> list[dict[str, Any]]:
    browser.execute_script(axe_source)
    result = browser.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "axe.run(document).then(r => done(r.violations.map(v => ({id: v.id, impact: v.impact, help: v.help,"
        " nodes: v.nodes.slice(0, 5).map(n => n.target.join(' '))})))).catch(e => done({error: String(e)}));"
    )
    assert isinstance(result, list), result
    return result


LABELS = """return Array.from(document.querySelectorAll('.chart svg text')).filter(t => t.closest('.chart').offsetParent
  !== null).map(t => {
  const m = t.getScreenCTM(), r = t.getBoundingClientRect(), s = t.ownerSVGElement.getBoundingClientRect();
  return {text: t.textContent, px: parseFloat(getComputedStyle(t).fontSize) * Math.hypot(m.a, m.b),
          inside: r.left >= s.left - 1 && r.right <= s.right + 1, chart: t.closest('.chart').className};
});"""

CUES = """return Array.from(document.querySelectorAll('.scroll-box')).map(box => {
  const inner = box.firstElementChild, before = getComputedStyle(box, '::before');
  const after = getComputedStyle(box, '::after');
  return {id: inner.querySelector('table').id, wider: inner.scrollWidth > inner.clientWidth + 1,
          marked: box.classList.contains('overflows'), line: before.display !== 'none' ? before.content : '',
          shade: after.content !== 'none' && after.content !== 'normal' ? after.backgroundImage : ''};
});"""


def _check_page(browser: Any, axe_source: str, url: str, shots: Path) -> dict[int, dict[str, Any]]:
    seen: dict[int, dict[str, Any]] = {}
    for width in WIDTHS:
        _open(browser, url, width)
        violations = _axe_violations(browser, axe_source)
        assert violations == [], (width, violations)
        labels = browser.execute_script(LABELS)
        assert labels, width  # the charts are there and visible
        small = [(label["text"], round(label["px"], 1)) for label in labels if label["px"] < MIN_LABEL_PX]
        assert not small, (width, small[:10])
        cut = [label["text"] for label in labels if not label["inside"]]
        assert not cut, (width, cut[:10])
        cues = browser.execute_script(CUES)
        for cue in cues:
            assert cue["marked"] == cue["wider"], (width, cue)
            if cue["wider"]:
                assert "scroll the table sideways" in cue["line"], (width, cue)
                assert "gradient" in cue["shade"], (width, cue)  # the right edge, before it is scrolled there
            else:
                assert cue["line"] in ("", "none") and not cue["shade"], (width, cue)
        seen[width] = {"labels": labels, "cues": cues, "page": browser.execute_script(PAGE_WIDTH)}
        assert seen[width]["page"] <= width, (width, seen[width]["page"])  # the page itself never scrolls sideways
        shots.mkdir(parents=True, exist_ok=True)
        browser.save_screenshot(str(shots / f"page-{width}.png"))
    return seen


PAGE_WIDTH = "return document.documentElement.scrollWidth;"


def _shots(tmp_path: Path, name: str) -> Path:
    keep = os.environ.get("LLMRG_SCREENSHOT_DIR")
    return Path(keep) / name if keep else tmp_path / "shots"


def test_toy_page_at_three_widths(driver: Any, axe_source: str, tmp_path: Path) -> None:
    index = build(write_fake_board(tmp_path), tmp_path / "site").index
    seen = _check_page(driver, axe_source, index.resolve().as_uri(), _shots(tmp_path, "toy"))
    assert {label["chart"] for label in seen[1440]["labels"]} == {"chart wide"}
    assert {label["chart"] for label in seen[390]["labels"]} == {"chart narrow"}  # labels above the rows
    assert not any(cue["wider"] for cue in seen[1440]["cues"])
    assert any(cue["wider"] and cue["id"] == "t-toy-test" for cue in seen[390]["cues"])


def test_scrolling_to_the_end_moves_the_edge_shade(driver: Any, tmp_path: Path) -> None:
    from selenium.webdriver.support.ui import WebDriverWait

    index = build(write_fake_board(tmp_path), tmp_path / "site").index
    _open(driver, index.resolve().as_uri(), 390)
    box = "document.getElementById('t-toy-test').closest('.scroll-box')"
    assert driver.execute_script(f"return {box}.className") == "scroll-box overflows at-start"
    driver.execute_script(f"const s = {box}.firstElementChild; s.scrollLeft = s.scrollWidth;")
    WebDriverWait(driver, 10).until(lambda d: "at-end" in d.execute_script(f"return {box}.className"))
    assert driver.execute_script(f"return getComputedStyle({box}, '::after').content") in ("none", "normal")
    shadow = driver.execute_script(f"return getComputedStyle({box}.firstElementChild).boxShadow")
    assert "inset" in shadow, shadow  # the left edge now has the columns scrolled past


def test_real_talk2car_page_at_three_widths(driver: Any, axe_source: str, tmp_path: Path, shared_data: Path) -> None:
    from leaderboard import build_talk2car

    result = build_talk2car(tmp_path / "site", shared_data=shared_data, n_boot=50)
    seen = _check_page(driver, axe_source, result.index.resolve().as_uri(), _shots(tmp_path, "talk2car"))
    assert any(cue["wider"] for cue in seen[390]["cues"])  # the test table is wider than a phone
    assert min(label["px"] for label in seen[390]["labels"]) >= MIN_LABEL_PX
