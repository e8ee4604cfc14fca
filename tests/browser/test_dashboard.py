"""Layer 6 for the dashboard: a real server (uvicorn, SQLite file, demo data) and Debian's Chromium driven by
playwright. Screenshots of every page go to $THROWLAB_SCREENSHOTS (default: the test's tmp folder)."""

from __future__ import annotations

import re

import httpx
import numpy as np
import pytest

from tests.browser.conftest import login as log_in
from tests.server.conftest import ServerProcess

PASSWORD = "demo-password-1"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from throwlab.demo import seed_demo
    from throwlab.settings import ServerSettings

    root = tmp_path_factory.mktemp("browser")
    db = root / "throwlab.db"
    seed_demo(ServerSettings(db=db), PASSWORD, progress=lambda msg: None)
    srv = ServerProcess(root, THROWLAB_WORKERS="1").start()
    yield srv
    srv.stop()


def login(browser, server, email):
    return log_in(browser, server, email, PASSWORD, height=900)


def test_coach_sees_roster_athlete_trends_session_and_throw(browser, server, shots):
    page = login(browser, server, "coach1@demo")
    page.wait_for_selector("table tbody tr.link")
    assert page.locator("table tbody tr.link").count() == 4
    page.screenshot(path=shots / "roster.png", full_page=True)
    page.locator("table tbody tr.link").first.click()
    page.wait_for_selector("#c-varus .main-svg")
    assert page.locator(".js-plotly-plot").count() == 3
    page.screenshot(path=shots / "athlete.png", full_page=True)
    page.locator("table tbody tr.link").first.click()            # a session
    page.wait_for_selector("table tbody tr.link svg.strip")
    page.screenshot(path=shots / "session.png", full_page=True)
    page.locator("table tbody tr.link").first.click()            # a throw
    page.wait_for_selector("#c-rot .main-svg")
    page.wait_for_selector("#c-load .main-svg")
    frame = page.frame_locator("#viewer")
    frame.locator("canvas").first.wait_for(timeout=60000)
    page.wait_for_timeout(4000)   # the recording loads and plays
    png = page.locator("#viewer").screenshot()
    page.screenshot(path=shots / "throw.png", full_page=True)
    (shots / "throw_3d.png").write_bytes(png)
    assert _non_blank(png) > 0.01


def _non_blank(png: bytes) -> float:
    """Share of the screenshot's pixels that are not (near) the white background."""
    import io

    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int32)
    return float(np.mean(rgb.min(axis=2) < 235))


def test_upload_a_bundle_and_watch_its_throws_appear(browser, server, shots, tmp_path):
    from throwlab.formats.bundle import write_bundle
    from throwlab.motion.simulate import SimulationSettings, simulate_session

    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=2, seed=77))
    bundle = tmp_path / "bullpen.zip"
    write_bundle(bundle, sim.recording, sim.athlete)
    page = login(browser, server, "coach1@demo")
    page.goto(f"{server.url}/#/upload")
    page.wait_for_selector("#athlete option", state="attached")
    page.set_input_files("#files", str(bundle))
    page.screenshot(path=shots / "upload.png", full_page=True)
    page.click("#go")
    page.wait_for_url(re.compile(r".*#/sessions/\d+$"))
    page.wait_for_selector("table tbody tr.link", timeout=120000)
    assert page.locator("table tbody tr.link").count() == 2
    page.screenshot(path=shots / "session_uploaded.png", full_page=True)


def test_a_bad_file_gets_a_readable_error(browser, server, tmp_path):
    bad = tmp_path / "upper_arm.csv"
    bad.write_text("Time (s),Gyroscope X (rad/s)\n0,1\n")
    page = login(browser, server, "coach1@demo")
    page.goto(f"{server.url}/#/upload")
    page.wait_for_selector("#athlete option", state="attached")
    page.set_input_files("#files", str(bad))
    page.click("#go")
    page.wait_for_selector(".error")
    assert "upper_arm.csv" in page.inner_text(".error")


def test_staff_flags_a_throw_and_finds_it_in_the_queue(browser, server, shots):
    page = login(browser, server, "staff1@demo")
    page.goto(f"{server.url}/#/roster")
    page.wait_for_selector("table tbody tr.link")
    page.locator("table tbody tr.link").nth(1).click()
    page.wait_for_selector("#c-varus .main-svg")
    page.locator("table tbody tr.link").first.click()
    page.wait_for_selector("table tbody tr.link svg.strip")
    page.locator("table tbody tr.link").last.click()
    page.wait_for_selector("#flag")
    note = "elbow felt tight after this one"
    page.fill("#note", note)
    page.click("#flag")
    page.wait_for_selector("[data-unflag]")
    page.goto(f"{server.url}/#/flags")
    page.wait_for_selector("table tbody tr.link")
    assert note in page.inner_text("table")
    page.screenshot(path=shots / "flags.png", full_page=True)


def test_a_player_sees_only_their_own_data(browser, server, shots):
    page = login(browser, server, "player1@demo")
    page.wait_for_selector("#c-varus .main-svg")
    page.screenshot(path=shots / "player_home.png", full_page=True)
    page.set_viewport_size({"width": 820, "height": 1180})   # a tablet, portrait: no sideways scrolling
    page.wait_for_timeout(500)
    assert page.evaluate("document.documentElement.scrollWidth") <= 821
    page.screenshot(path=shots / "player_home_tablet.png", full_page=True)
    page.set_viewport_size({"width": 1280, "height": 900})
    mine = int(re.search(r"#/athletes/(\d+)", page.url).group(1))
    # another athlete's page and throw: "not found" in the UI and 404 from the API
    coach = httpx.Client(base_url=server.url + "/api/v1")
    r = coach.post("/auth/login", json={"email": "coach1@demo", "password": PASSWORD})
    others = [a["id"] for a in coach.get("/athletes").json()["items"] if a["id"] != mine]
    other_throw = coach.get("/throws", params={"athlete_id": others[0], "limit": 1}).json()["items"][0]["id"]
    page.goto(f"{server.url}/#/athletes/{others[0]}")
    page.wait_for_selector(".error")
    assert "Not found" in page.inner_text(".error")
    page.goto(f"{server.url}/#/throws/{other_throw}")
    page.wait_for_selector(".error")
    cookies = {c["name"]: c["value"] for c in page.context.cookies()}
    api = httpx.Client(base_url=server.url + "/api/v1", cookies=cookies)
    assert api.get(f"/athletes/{others[0]}").status_code == 404
    assert api.get(f"/throws/{other_throw}").status_code == 404
    assert api.get(f"/dashboard/throws/{other_throw}").status_code == 404
    assert r.status_code == 200


def test_a_coach_sees_and_sets_the_body_model_and_what_ir_velocity_measures(browser, server, shots):
    """Issue 11: the athlete page names the body table and which values are measured or estimated, a coach sets
    the height and sex there, and the help says that IR velocity is the humerus' spin in space."""
    page = login(browser, server, "coach1@demo")
    page.wait_for_selector("table tbody tr.link")
    page.locator("table tbody tr.link").last.click()
    page.wait_for_selector("#body-card")
    assert "de Leva 1996" in page.inner_text("#body-card")
    height_row = page.locator("#body-card tr", has_text="height").first
    assert "estimated" in height_row.inner_text()             # the demo athletes' heights were never measured
    assert "trunk" in page.inner_text("#ir-help") and "in space" in page.inner_text("#ir-help")
    page.fill("#body-height-in", "1.87")
    page.select_option("#body-sex", "male")
    page.click("#body-save")
    page.locator("#body-height", has_text="1.87").wait_for()
    height_row = page.locator("#body-card tr", has_text="height").first
    assert "measured" in height_row.inner_text() and "sex male" in page.inner_text("#body-card")
    page.screenshot(path=shots / "athlete_body.png", full_page=True)
    page.fill("#body-height-in", "4")                       # out of range: the server's message, nothing saved
    page.click("#body-save")
    page.wait_for_selector("#body-err .error")
    assert "height_m" in page.inner_text("#body-err")
    page.locator("table tbody tr.link").first.click()            # a session, then a throw: the help is there too
    page.wait_for_selector("table tbody tr.link svg.strip")
    assert "trunk" in page.get_attribute("th[title]", "title")
    page.locator("table tbody tr.link").first.click()
    page.wait_for_selector("#c-rot .main-svg")
    assert "trunk" in page.inner_text("#ir-help")
