"""Helpers of the live-session server tests (tests/server/test_live_*.py): a websocket client that collects
the server's messages in a thread, simulated streams, and comparisons of throws."""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import httpx
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from throwlab.formats.bundle import athlete_to_json
from throwlab.live.protocol import recording_to_lines
from throwlab.motion.simulate import SimulatedSession, SimulationSettings, simulate_session

from .conftest import API, Api, ServerProcess, wait_for

METRICS = ("peak_elbow_varus_torque_nm", "peak_shoulder_ir_torque_nm", "peak_ir_velocity_dps",
           "peak_elbow_extension_dps", "peak_pronation_dps", "peak_elbow_force_n", "peak_forearm_speed_dps")
_SIMS: dict = {}


def sim_session(fs_hz: float, n_throws: int, seed: int, handedness: str = "right") -> SimulatedSession:
    key = (fs_hz, n_throws, seed, handedness)
    if key not in _SIMS:
        _SIMS[key] = simulate_session(SimulationSettings(fs_hz=fs_hz, n_throws=n_throws, seed=seed,
                                                         handedness=handedness))
    return _SIMS[key]


def stream_of(sim: SimulatedSession) -> bytes:
    """The simulated device's protocol stream (both sensors interleaved, 16-bit counters)."""
    return b"".join(recording_to_lines(sim.recording.upper_arm, sim.recording.forearm))


def make_athlete(admin: Api, team_id: int, name: str, sim: SimulatedSession, user_id: int | None = None) -> dict:
    """An athlete record with the simulated athlete's body (what the upload's session.json says)."""
    body = athlete_to_json(sim.athlete)
    extra = {"user_id": user_id} if user_id is not None else {}
    return admin.ok("POST", "/athletes", 201, json={"team_id": team_id, "name": name, **body, **extra})


def ws_url(server: ServerProcess, session_id: int) -> str:
    return server.url.replace("http://", "ws://") + f"{API}/live/{session_id}"


@dataclass
class LiveClient:
    """A websocket source: sends bytes, collects every server message in a reader thread."""

    ws: Any
    hello: dict
    messages: list[dict] = field(default_factory=list)
    closed: threading.Event = field(default_factory=threading.Event)
    close_code: int | None = None

    @classmethod
    def open(cls, server: ServerProcess, session_id: int, api: Api | None = None, headers: dict | None = None,
             ) -> "LiveClient":
        hdrs = dict(headers or {})
        if api is not None:
            hdrs["Authorization"] = api.client.headers["Authorization"]
        ws = connect(ws_url(server, session_id), additional_headers=hdrs, max_size=None, open_timeout=30)
        hello = json.loads(ws.recv(timeout=60))
        client = cls(ws, hello)
        threading.Thread(target=client._read, daemon=True).start()
        return client

    def _read(self) -> None:
        try:
            while True:
                self.messages.append(json.loads(self.ws.recv()))
        except ConnectionClosed as exc:
            self.close_code = exc.rcvd.code if exc.rcvd is not None else None
        except Exception:  # the socket went away (a killed server)
            pass
        finally:
            self.closed.set()

    def send_stream(self, data: bytes, chunk: int = 8192) -> None:
        for i in range(0, len(data), chunk):
            self.ws.send(data[i:i + chunk])

    def control(self, msg: dict) -> None:
        self.ws.send(json.dumps(msg))

    def of(self, kind: str) -> list[dict]:
        return [m for m in list(self.messages) if m.get("type") == kind]

    def acked(self) -> int:
        stats = self.of("stats")
        return stats[-1]["received_bytes"] if stats else self.hello["received_bytes"]

    def wait_acked(self, n: int, timeout: float = 60.0) -> dict:
        wait_for(lambda: self.acked() >= n, timeout, f"the server to store {n} bytes (has {self.acked()})")
        return self.of("stats")[-1]

    def wait(self, kind: str, count: int = 1, timeout: float = 60.0) -> list[dict]:
        return wait_for(lambda: len(self.of(kind)) >= count and self.of(kind), timeout,
                        f"{count} {kind!r} message(s); got {[m.get('type') for m in self.messages][-20:]}")

    def close(self) -> None:
        try:
            self.ws.close()
        except Exception:
            pass


def refusal(server: ServerProcess, session_id: int, headers: dict | None = None) -> tuple[dict, int | None]:
    """Open the websocket expecting a refusal: (the error message, the close code)."""
    with connect(ws_url(server, session_id), additional_headers=headers or {}, open_timeout=30) as ws:
        msg = json.loads(ws.recv(timeout=30))
        try:
            ws.recv(timeout=30)
        except ConnectionClosed as exc:
            return msg, exc.rcvd.code if exc.rcvd is not None else None
    raise AssertionError("the server did not close the websocket")


def uploaded_throws(api: Api, athlete_id: int, bundle: bytes) -> list[dict]:
    """The throws of ``bundle`` (zip bytes) uploaded for the athlete and analysed: the reference a live
    session of the same samples must match."""
    up = api.upload_zip(athlete_id, bundle)
    assert up.status_code == 202, up.text
    wait_job_done(api, up.json()["job"]["id"])
    return live_throws(api, up.json()["session"]["id"])


def live_throws(api: Api, session_id: int) -> list[dict]:
    items = api.ok("GET", "/throws", params={"session_id": session_id, "sort": "recorded_at", "limit": 500})["items"]
    return sorted(items, key=lambda t: t["index"])


def assert_same_throws(got: list[dict], ref: list[dict], fs_hz: float, rel: float = 0.01,
                       samples: float = 2.0) -> None:
    """Same throws: count, indices, quality, peaks within ``rel``, times within ``samples`` samples."""
    assert [t["index"] for t in got] == [t["index"] for t in ref], (got, ref)
    for a, b in zip(got, ref):
        for key in ("start_s", "end_s", "release_s"):
            if b[key] is None:
                assert a[key] is None, key
            else:
                assert abs(a[key] - b[key]) <= samples / fs_hz + 1e-9, (key, a[key], b[key])
        for key in METRICS:
            if b[key] is None:
                assert a[key] is None, key
            else:
                assert abs(a[key] - b[key]) <= rel * abs(b[key]) + 1e-9, (key, a[key], b[key])
        assert a["quality"] == b["quality"]


def sse_events(server: ServerProcess, api: Api, session_id: int, out: list, stop: threading.Event) -> None:
    """Read the session's server-sent events into ``out`` as (event, data) until the stream ends (a thread)."""
    headers = {"Authorization": api.client.headers["Authorization"]}
    with httpx.Client(base_url=server.url + API, timeout=httpx.Timeout(60.0, read=30.0)) as c:
        with c.stream("GET", f"/live/{session_id}/events", headers=headers) as r:
            assert r.status_code == 200, r.read()
            assert r.headers["content-type"].startswith("text/event-stream")
            event = None
            for line in r.iter_lines():
                if stop.is_set():
                    return
                if line.startswith("event: "):
                    event = line[7:]
                elif line.startswith("data: "):
                    out.append((event, json.loads(line[6:])))
                elif line.startswith(":"):
                    out.append(("comment", line))


def wait_job_done(api: Api, job_id: int, timeout: float = 90.0) -> dict:
    job = api.wait_job(job_id, timeout=timeout)
    assert job["status"] == "done", job
    return job


def until(predicate, timeout: float, what: str):
    return wait_for(predicate, timeout, what)


def now() -> float:
    return time.monotonic()
