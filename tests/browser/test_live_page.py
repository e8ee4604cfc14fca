"""Layer 6 for live sessions in the dashboard: a real server (uvicorn, SQLite file), Debian's Chromium driven
by playwright, a simulated device streaming over the live websocket (``websockets``' sync client) while the
page is open, and a viser-protocol client (tests/viewer/viser_wire.py) reading the live 3-D view through the
same proxy the page's iframe uses. Screenshots go to $THROWLAB_SCREENSHOTS (default: the test's tmp folder).
"""

from __future__ import annotations

import io
import json
import re
import threading
import time
from datetime import datetime, timezone
from zoneinfo import ZoneInfo

import httpx
import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from tests.browser.conftest import login as log_in
from tests.server.conftest import ADMIN_EMAIL, ADMIN_PASSWORD, API, PASSWORD, Api, ServerProcess, make_users
from tests.viewer.viser_wire import ViserWatcher
from throwlab.live.protocol import recording_to_lines
from throwlab.motion.simulate import SimulationSettings, simulate_session

SPEED = 3.0            # the simulated device streams this many times faster than real time
CHUNK_S = 0.1          # data time per websocket frame


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    srv = ServerProcess(tmp_path_factory.mktemp("live_browser"), THROWLAB_WORKERS="1").start()
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def people(server):
    """Team A (coach, staff, player + athlete) and team B (the same): ids by role."""
    admin = Api(server, ADMIN_EMAIL, ADMIN_PASSWORD)
    a = admin.ok("POST", "/teams", 201, json={"name": "Bullpen A"})["id"]
    b = admin.ok("POST", "/teams", 201, json={"name": "Bullpen B"})["id"]
    return {"A": {**make_users(admin, a, "a"), "team_id": a}, "B": {**make_users(admin, b, "b"), "team_id": b}}


@pytest.fixture(scope="module")
def device_lines() -> list[bytes]:
    """A simulated device's stream: 250 Hz, an alignment trial and 2 throws, ~37 s."""
    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=2, seed=77))
    return list(recording_to_lines(sim.recording.upper_arm, sim.recording.forearm))


def login(browser, server, email, timezone_id=None):
    return log_in(browser, server, email, PASSWORD, height=1000, timezone_id=timezone_id)


def _cookie(page) -> str:
    return next(c["value"] for c in page.context.cookies() if c["name"] == "throwlab_session")


def _ws(server, path: str) -> str:
    return f"ws://127.0.0.1:{server.port}{API}{path}"


class Device(threading.Thread):
    """Streams ``lines`` into live session ``sid`` over the websocket, SPEED× real time, reading the server's
    messages as they come (hello, stats, throw); ``stop`` cuts it short. With ``hold_at`` it waits before
    that line until ``release`` is set (then goes on at its rate)."""

    def __init__(self, server, token: str, sid: int, lines: list[bytes], hold_at: int | None = None) -> None:
        super().__init__(daemon=True)
        self.ws = connect(_ws(server, f"/live/{sid}"), additional_headers={"Authorization": f"Bearer {token}"},
                          open_timeout=30)
        hello = json.loads(self.ws.recv(timeout=30))
        assert hello["type"] == "hello" and hello["received_bytes"] == 0, hello
        self.lines, self.messages, self.error = lines, [], None
        self.stop = threading.Event()
        self.done = threading.Event()
        self.hold_at, self.release = hold_at, threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        try:
            for m in self.ws:
                self.messages.append(json.loads(m))
        except ConnectionClosed:
            pass

    def run(self) -> None:
        try:
            per = int(round(2 * 250 * CHUNK_S))      # two sensors at 250 Hz
            t0 = time.monotonic()
            for k in range(0, len(self.lines), per):
                if self.stop.is_set():
                    return
                if self.hold_at is not None and k >= self.hold_at and not self.release.is_set():
                    waited = time.monotonic()
                    self.release.wait(60)
                    t0 += time.monotonic() - waited
                self.ws.send(b"".join(self.lines[k:k + per]))
                ahead = t0 + (k // per + 1) * CHUNK_S / SPEED - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
        except Exception as e:  # noqa: BLE001 - reported by the test
            self.error = e
        finally:
            self.done.set()

    def close(self) -> None:
        self.stop.set()
        self.ws.close()


def _bearer(server, email: str) -> str:
    api = Api(server, email, PASSWORD)
    return api.client.headers["Authorization"].split(" ", 1)[1]


def _png_diff(a: bytes, b: bytes) -> float:
    from PIL import Image

    x = np.asarray(Image.open(io.BytesIO(a)).convert("RGB"), dtype=np.int32)
    y = np.asarray(Image.open(io.BytesIO(b)).convert("RGB"), dtype=np.int32)
    return float(np.mean(np.abs(x - y).max(axis=2) > 24))


def _moving_arm(page, watcher: ViserWatcher, timeout: float = 90.0) -> tuple[bytes, bytes]:
    """Two screenshots of the live view's middle (the arm; the GUI panels float at its sides) taken a few
    pose updates apart that differ; fails after ``timeout`` s without such a pair."""
    from PIL import Image

    def shot() -> bytes:
        img = Image.open(io.BytesIO(page.locator("#viewer").screenshot()))
        w, h = img.size
        out = io.BytesIO()
        img.crop((int(0.3 * w), 0, int(0.68 * w), h)).save(out, format="PNG")
        return out.getvalue()

    node = "/world/live/forearm"
    deadline = time.monotonic() + timeout
    prev = shot()
    while time.monotonic() < deadline:
        n = len(watcher.history.get(node, ()))
        watcher.wait_for(lambda w: len(w.history.get(node, ())) >= n + 3, max(deadline - time.monotonic(), 1),
                         "the live pose to move")
        page.wait_for_timeout(200)   # the page's client draws what the watcher just got
        cur = shot()
        if _png_diff(prev, cur) > 0.0005:
            return prev, cur
        prev = cur
    raise AssertionError(f"the rendered arm did not move within {timeout:.0f} s")


def _non_blank(png: bytes) -> float:
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int32)
    return float(np.mean(rgb.min(axis=2) < 235))


def test_a_coach_watches_throws_and_the_moving_arm_arrive_live(browser, server, people, device_lines, shots):
    a = people["A"]
    coach = Api(server, "a-coach@test", PASSWORD)
    sensor = coach.ok("POST", "/sensors", 201, json={"team_id": a["team_id"], "serial": "IMU-UA-7"})
    # a coach far east of UTC (UTC+14): their day — the setup's — is often not the UTC date
    zone = "Pacific/Kiritimati"
    today = datetime.now(ZoneInfo(zone)).date().isoformat()
    setup = coach.ok("POST", "/setups", 201, json={"athlete_id": a["athlete"], "date": today,
                                                   "upper_arm_sensor_id": sensor["id"]})
    page = login(browser, server, "a-coach@test", timezone_id=zone)
    page.goto(f"{server.url}/#/athletes/{a['athlete']}")
    page.wait_for_selector("#no-throws")  # nothing analysed yet: said so, no empty charts, no "-Infinity"
    assert "Infinity" not in page.inner_text(".kpis")
    # "Go live" asks for the setup of the day (today's preselected, named by its sensors) and the ball
    page.click("#golive")
    page.wait_for_selector("#golive-form")
    assert page.input_value("#golive-setup") == str(setup["id"])
    assert "IMU-UA-7" in page.inner_text("#golive-setup")
    page.screenshot(path=shots / "go_live_form.png")
    page.fill("#golive-ball", "3")
    page.click("#golive-start")
    page.wait_for_selector("#golive-err .error:has-text('kilograms')")
    page.fill("#golive-ball", "0.145")
    page.click("#golive-start")
    page.wait_for_url(re.compile(r".*#/live/\d+$"))
    sid = int(re.search(r"#/live/(\d+)$", page.url).group(1))
    created = coach.ok("GET", f"/live/{sid}")
    assert created["session"]["setup_id"] == setup["id"] and created["ball_mass_kg"] == 0.145
    assert abs(datetime.fromisoformat(created["session"]["recorded_at"].replace("Z", "+00:00"))
               - datetime.now(timezone.utc)).total_seconds() < 120
    page.wait_for_selector("#state-title:has-text('Waiting for the sensors')")
    assert "No throws yet" in page.inner_text("#throws")
    page.evaluate("window.__same_page = true")          # a reload would drop it
    frame = page.frame_locator("#viewer")
    frame.locator("canvas").first.wait_for(timeout=60000)
    frame.get_by_text(re.compile("waiting for the sensors")).first.wait_for(timeout=60000)

    # a second viewer through the same proxy, with the browser's cookie (what the iframe's client sends)
    watcher = ViserWatcher(_ws(server, f"/live/{sid}/viser"),
                           additional_headers={"Cookie": f"throwlab_session={_cookie(page)}", "Origin": server.url})
    device = None
    try:
        watcher.wait_for(lambda w: "/world/live/forearm/wrist" in w.nodes, 30, "the live arm")
        # the device holds after 1 s of samples, inside the alignment trial's first still: the page says what to do
        device = Device(server, _bearer(server, "a-coach@test"), sid, device_lines, hold_at=2 * 250)
        t_start = time.monotonic()
        device.start()
        page.wait_for_selector("#state-title:has-text('Streaming')", timeout=30000)
        assert "neutral posture" in page.inner_text("#alignment-hint")
        device.release.set()

        # the arm moves in the 3-D view while the athlete moves: the rendered view changes between two new poses
        before, after = _moving_arm(page, watcher)
        assert _non_blank(before) > 0.01 and _png_diff(before, after) > 0.0005
        (shots / "live_3d_moving.png").write_bytes(after)

        # the throws appear without a reload, in the session page's format
        page.wait_for_function("() => document.querySelectorAll('#throws tbody tr.link').length >= 2", timeout=120000)
        assert page.evaluate("window.__same_page === true")
        rows = page.locator("#throws tbody tr.link")
        assert rows.count() == 2
        assert rows.nth(0).locator("td").nth(0).inner_text().strip() == "1"
        assert re.fullmatch(r"#/throws/\d+", rows.nth(1).locator("a").get_attribute("href"))
        page.wait_for_selector("#throws tbody tr.link svg.strip")       # the chain strip, as on the session page
        assert rows.nth(0).locator(".pill").first.inner_text() in ("ok", "warn", "bad")
        device.done.wait(60)
        assert device.error is None, device.error
        elapsed = time.monotonic() - t_start

        # the 3-D view got each throw (paths, chain bars, peak load) and the pose at display rate at most
        drawn = {"/world/throw/paths/wrist", "/world/throw/paths/shoulder", "/world/throw/timing/ext",
                 "/world/throw/peaks/peak_elbow_varus_torque/arrows"}
        watcher.wait_for(lambda w: drawn <= set(w.nodes), 30, "the throw in the 3-D view")
        frame.get_by_text(re.compile(r"Last: Throw 2")).first.wait_for(timeout=30000)
        updates = watcher.history["/world/live/forearm"]
        assert len({tuple(np.round(p, 4)) for _, p in updates}) > 10
        assert len(updates) <= 31 * elapsed + 10, (len(updates), elapsed)
        assert any(m["type"] == "throw" for m in device.messages)

        # the stream's counts, as a coach reads them
        page.wait_for_function("() => document.querySelector('#n-throws').textContent.trim() === '2'", timeout=30000)
        samples = page.inner_text("#n-samples")
        assert re.fullmatch(r"[1-9]\d* / [1-9]\d*", samples.strip()), samples
        assert page.inner_text("#n-malformed").strip() == "0" and page.inner_text("#n-lost").strip() == "0"
        page.screenshot(path=shots / "live_page.png", full_page=True)
        (shots / "live_3d.png").write_bytes(page.locator("#viewer").screenshot())

        # end it from the page: the session page follows its analysis; the 3-D view closes
        page.click("#end")
        page.click("#end-yes")
        page.wait_for_url(re.compile(rf".*#/sessions/{sid}$"))
        page.wait_for_selector("h1 .pill")
        watcher.wait_for(lambda w: w.close_code is not None, 30, "the 3-D view to close after the end")
        assert watcher.close_code == 4410, watcher.close_code
    finally:
        watcher.close()
        if device is not None:
            device.close()
        page.close()


def test_the_live_view_is_for_the_sessions_viewers_only(browser, server, people, shots):
    a = people["A"]
    coach = Api(server, "a-coach@test", PASSWORD)
    live = coach.ok("POST", "/live", 201, json={"athlete_id": a["athlete"]})
    sid = live["session"]["id"]
    assert live["state"] == "waiting"

    # a player of another team: the view and the session do not exist for them
    other = Api(server, "b-player@test", PASSWORD, mode="cookie")
    assert other.get(f"/live/{sid}/view").status_code == 404
    assert other.get(f"/live/{sid}").status_code == 404
    cookie = other.client.cookies.get("throwlab_session")
    refused = ViserWatcher(_ws(server, f"/live/{sid}/viser"),
                           additional_headers={"Cookie": f"throwlab_session={cookie}", "Origin": server.url})
    refused.wait_for(lambda w: w.close_code is not None, 30, "the other team's socket to close")
    assert refused.close_code == 4404 and not refused.nodes
    # no login, and the coach's own cookie from a foreign page
    anon = ViserWatcher(_ws(server, f"/live/{sid}/viser"))
    anon.wait_for(lambda w: w.close_code is not None, 30, "the anonymous socket to close")
    assert anon.close_code == 4401 and not anon.nodes
    coach_cookie = Api(server, "a-coach@test", PASSWORD, mode="cookie").client.cookies.get("throwlab_session")
    foreign = ViserWatcher(_ws(server, f"/live/{sid}/viser"),
                           additional_headers={"Cookie": f"throwlab_session={coach_cookie}",
                                               "Origin": "http://evil.example"})
    foreign.wait_for(lambda w: w.close_code is not None, 30, "the foreign page's socket to close")
    assert foreign.close_code == 4403 and not foreign.nodes

    # the team's staff may watch (not stream): the view opens for them
    staff = Api(server, "a-staff@test", PASSWORD)
    link = staff.ok("GET", f"/live/{sid}/view")
    assert link["websocket_path"] == f"{API}/live/{sid}/viser" and link["viewer_url"].startswith("/viewer/?websocket=")
    ok = ViserWatcher(_ws(server, f"/live/{sid}/viser"),
                      additional_headers={"Authorization": staff.client.headers["Authorization"]})
    try:
        ok.wait_for(lambda w: "/world/live/forearm/wrist" in w.nodes, 30, "the staff's view")
    finally:
        ok.close()

    # in the dashboard: the other team's player gets "not found"; the coach sees the session as live
    page = login(browser, server, "b-player@test")
    try:
        page.goto(f"{server.url}/#/live/{sid}")
        page.wait_for_selector(".error")
        assert "not found" in page.inner_text(".error").lower()
    finally:
        page.close()
    page = login(browser, server, "a-coach@test")
    try:
        page.wait_for_selector("#live-now")
        assert "a athlete" in page.inner_text("#live-now")
        page.goto(f"{server.url}/#/athletes/{a['athlete']}")
        page.wait_for_selector("tr.link .pill.live")
        page.screenshot(path=shots / "live_badge.png", full_page=True)
        page.locator("tr.link", has=page.locator(".pill.live")).first.click()
        page.wait_for_url(re.compile(rf".*#/live/{sid}$"))
        page.wait_for_selector("#state-title:has-text('Waiting for the sensors')")
    finally:
        page.close()
    coach.ok("POST", f"/live/{sid}/end", 202)
    assert httpx.get(f"{server.url}{API}/live/{sid}/view", headers=coach.client.headers).status_code == 410
