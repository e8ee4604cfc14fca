"""What the browser tests share: Debian's chromium (driven by playwright) and where screenshots go."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]


@pytest.fixture(scope="module")
def shots(tmp_path_factory) -> Path:
    """Screenshots: $THROWLAB_SCREENSHOTS when set, else the test's tmp folder."""
    out = Path(os.environ.get("THROWLAB_SCREENSHOTS") or tmp_path_factory.mktemp("screens"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def require_chromium() -> None:
    """Fail (not skip: the dashboard must be tested) with the way to install it when the browser is missing."""
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        pytest.fail(f"the browser tests drive Debian's chromium, which is not installed ({CHROMIUM}): "
                    "apt-get install chromium (as root; .ci/run does it)", pytrace=False)


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    require_chromium()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def login(browser, server, email: str, password: str, height: int = 900, timezone_id: str | None = None):
    """A new page logged in through the dashboard's login form (``timezone_id``: the browser's time zone,
    e.g. "Pacific/Kiritimati"; default the machine's)."""
    page = browser.new_page(viewport={"width": 1280, "height": height},
                            **({"timezone_id": timezone_id} if timezone_id else {}))
    page.goto(f"{server.url}/#/login")
    page.fill("#email", email)
    page.fill("#password", password)
    page.click("button[type=submit]")
    page.wait_for_selector("header.top:not([hidden])")
    return page
