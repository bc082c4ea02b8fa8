"""The /submit form in a real headless Chromium (selenium + Debian's chromium-driver) against a real server.

Signs in with a token, uploads a file through the form, sees its status turn ``done``, publishes
it and finds the entry on ``/``. Skips with a reason where Chromium or chromedriver is missing
(Debian: ``apt-get install chromium chromium-driver``).
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import pytest
from chromium_flags import CHROMIUM_FLAGS

pytest.importorskip("fastapi", reason="the [serve] extra is not installed")
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")

from serve_support import Server, make_board, prepare_splits, serve_args  # noqa: E402

pytestmark = pytest.mark.slow
FLAGS = CHROMIUM_FLAGS
METHOD = "Form <b>upload</b>"


def _browser(profile: Path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not chromium or not driver:
        pytest.skip("no chromium/chromedriver (Debian: apt-get install chromium chromium-driver)")
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = chromium
    for flag in [*FLAGS, f"--user-data-dir={profile}"]:
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(driver), options=options)


def _until(browser, condition, timeout: float = 60):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        browser.get(browser.current_url)
        if condition():
            return
        time.sleep(0.5)
    raise AssertionError(f"timed out on {browser.current_url}: {browser.page_source[-1500:]}")


def _submit(browser, button) -> None:
    """Click a form's button and wait until the answer to the POST has loaded: reading the page before
    that finds the old page's elements, which go stale under the reader.

    The old page is marked, and the wait is for a loaded document without the mark. Asking whether the
    old ``<html>`` element went stale instead raced the navigation: while Chromium swaps documents it can
    answer "Node with given id does not belong to the document", an error selenium does not map to a
    stale element (CI on fa68218). Errors while the documents swap are retried until the deadline."""
    from selenium.common.exceptions import WebDriverException
    from selenium.webdriver.support.ui import WebDriverWait

    browser.execute_script("document.documentElement.dataset.leaving = 'yes'")
    button.click()
    WebDriverWait(browser, 60, ignored_exceptions=(WebDriverException,)).until(
        lambda driver: driver.execute_script(
            "return document.readyState === 'complete' && document.documentElement.dataset.leaving === undefined"
        )
    )


def test_upload_through_the_form_then_publish(tmp_path: Path) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    from leaderboard.serve.admin import create_team
    from leaderboard.serve.db import open_database

    board = make_board(tmp_path, f"sqlite:///{tmp_path / 'serve.db'}", prepare_splits(tmp_path / "talk2car"))
    engine = open_database(board.settings.db_url)
    token = create_team(engine, "Lab <i>A</i>")
    engine.dispose()
    pred = board.predictions("form.jsonl", "val")
    server = Server(serve_args(board), tmp_path / "server.log")
    profile = Path(tempfile.mkdtemp(prefix="llmrg-chromium-"))
    browser = None
    try:
        browser = _browser(profile)
        browser.get(server.url + "/submit")
        browser.find_element(By.NAME, "token").send_keys(token)
        _submit(browser, browser.find_element(By.CSS_SELECTOR, "#login button"))
        assert "Submissions of Lab <i>A</i>" in browser.find_element(By.TAG_NAME, "h1").text  # as text, escaped
        browser.find_element(By.NAME, "file").send_keys(str(pred))
        browser.find_element(By.NAME, "method").send_keys(METHOD)
        Select(browser.find_element(By.NAME, "split")).select_by_value("val")
        _submit(browser, browser.find_element(By.CSS_SELECTOR, "#upload button"))
        assert "submission 1 queued" in browser.find_element(By.ID, "message").text
        state = lambda: browser.find_element(By.CSS_SELECTOR, "#submission-1 .state").text  # noqa: E731
        _until(browser, lambda: state() == "done")
        assert "Acc@0.5" in browser.find_element(By.ID, "submission-1").text
        _submit(browser, browser.find_element(By.ID, "publish-1"))
        _until(browser, lambda: "published" in browser.find_element(By.ID, "submission-1").text)
        browser.get(server.url + "/")
        assert METHOD in browser.find_element(By.TAG_NAME, "body").text  # "<b>" shown as text, not markup
    finally:
        if browser is not None:
            browser.quit()
        server.stop()
        shutil.rmtree(profile, ignore_errors=True)
