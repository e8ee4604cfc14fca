"""Live sessions over the websocket, against a real uvicorn server and SQLite file (docs/live_api.md).

A simulated session (the simulator + the protocol writer: a simulated device) is streamed into a live
session and compared with uploading the same session as a bundle; garbage in the stream is counted and
reported; two sessions stream at once; the access rules of the websocket and the routes.
"""

from __future__ import annotations

import hashlib
import json
import threading
import time

import numpy as np
import pytest

from tests.live.bad_lines import BAD_LINES
from throwlab.live.protocol import LineParser
from throwlab.live.session import LiveAnalyzer, LiveSettings
from throwlab.motion.pipeline import AnalysisSettings

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, PASSWORD, Api, ServerProcess, make_users, wait_for, zip_bytes
from .live_support import (LiveClient, assert_same_throws, live_throws, make_athlete, refusal, sim_session,
                           sse_events, stream_of, wait_job_done)

FS_HZ = 250.0


@pytest.fixture(scope="module")
def srv(tmp_path_factory):
    root = tmp_path_factory.mktemp("live")
    s = ServerProcess(root, THROWLAB_LIVE_SERIAL_PORTS=f"/dev/ttyUSB*,{root}/*.db").start()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def admin(srv) -> Api:
    return Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)


@pytest.fixture(scope="module")
def teams(admin):
    """Two teams with a coach, a staff member and a player (linked to an athlete) each."""
    out = {}
    for name in ("red", "blue"):
        team = admin.ok("POST", "/teams", 201, json={"name": name})
        out[name] = {"team_id": team["id"], **make_users(admin, team["id"], name)}
    return out


def login(srv, who: str, mode: str = "bearer") -> Api:
    return Api(srv, who, PASSWORD, mode=mode)


def paced(client: LiveClient, data: bytes, seconds: float, chunk: int = 4096) -> None:
    """Send ``data`` spread over about ``seconds`` of wall time."""
    n = max(1, len(data) // chunk)
    t0 = time.monotonic()
    for k, i in enumerate(range(0, len(data), chunk)):
        client.ws.send(data[i:i + chunk])
        lag = t0 + seconds * (k + 1) / n - time.monotonic()
        if lag > 0:
            time.sleep(lag)


# ----------------------------------------------------------------------------------------------- tests


def test_stream_gives_the_upload_throws_and_the_ended_session_is_the_upload(srv, admin, teams, bundles):
    """The same simulated session uploaded as a bundle and streamed live: the throws stored while streaming
    match the upload's (peaks within 1 %, times within 2 samples); after the end, the analysis job of the
    stored stream gives the upload's numbers; the stream file is kept byte for byte."""
    sim = sim_session(FS_HZ, 2, seed=21)
    athlete = make_athlete(admin, teams["red"]["team_id"], "streamer", sim)
    up = admin.upload_zip(athlete["id"], zip_bytes(bundles(FS_HZ, 2, 21)))
    assert up.status_code == 202, up.text
    wait_job_done(admin, up.json()["job"]["id"])
    ref = live_throws(admin, up.json()["session"]["id"])
    assert len(ref) == 2

    live = admin.ok("POST", "/live", 201, json={"athlete_id": athlete["id"], "notes": "bullpen"})
    sid = live["session"]["id"]
    assert live["state"] == "waiting" and live["session"]["status"] == "live" and live["session"]["source"] == "live"
    assert live["stats"]["received_bytes"] == 0 and live["throws"] == 0
    assert (srv.data / "live" / f"{sid}.txt").read_bytes() == b""

    events: list = []
    stop = threading.Event()
    reader = threading.Thread(target=sse_events, args=(srv, admin, sid, events, stop), daemon=True)
    reader.start()
    wait_for(lambda: events, 30, "the first server-sent event")
    assert events[0][0] == "status" and events[0][1]["state"] == "waiting"

    data = stream_of(sim)
    client = LiveClient.open(srv, sid, admin)
    assert client.hello == {"type": "hello", "session_id": sid, "received_bytes": 0}
    paced(client, data, seconds=5.0)  # ~7x real time: pose events while the arm moves
    stats = client.wait_acked(len(data))
    assert stats["received_bytes"] == len(data)
    throw_msgs = client.wait("throw", 2)
    got = live_throws(admin, sid)
    assert_same_throws(got, ref, FS_HZ)
    assert [m["throw"]["id"] for m in throw_msgs] == [t["id"] for t in got]
    assert all(t["analysis_version"].endswith("(live)") for t in got)

    n_lines = data.count(b"\n")
    snap = admin.ok("GET", f"/live/{sid}")
    assert snap["state"] == "streaming" and snap["source"] == "websocket" and snap["throws"] == 2
    assert snap["analysis"].startswith("ready") and snap["alignment"] is not None
    st = snap["stats"]
    assert st["lines"] == st["lines_ok"] == n_lines and st["malformed"] == {} and st["lost_samples"] == 0
    assert st["samples"] == {"upper_arm": sim.recording.upper_arm.n_samples,
                             "forearm": sim.recording.forearm.n_samples}
    assert st["t_last_s"] == pytest.approx(sim.recording.upper_arm.t_s[-1], abs=1e-6)
    assert sid in [x["session"]["id"] for x in admin.ok("GET", "/live")["items"]]
    assert admin.ok("GET", f"/sessions/{sid}")["status"] == "live"

    ended = admin.ok("POST", f"/live/{sid}/end", 202)
    assert ended["session"]["id"] == sid and ended["session"]["status"] in ("queued", "analysing", "analysed")
    job_id = ended["job"]["id"]
    assert client.wait("ended")[0]["job_id"] == job_id
    assert client.closed.wait(10) and client.close_code == 1000
    assert client.of("stats")[-1]["received_bytes"] == len(data)
    wait_for(lambda: any(e == "ended" for e, _ in events), 30, "the ended event")
    reader.join(10)
    assert not reader.is_alive(), "the event stream did not end after the session ended"
    stop.set()

    # the event stream: a status first, the throws as ThrowPublic, poses of a plausible arm, then the end
    kinds = [e for e, _ in events if e != "comment"]
    assert kinds[0] == "status" and kinds[-1] == "ended" and kinds.count("ended") == 1
    assert [d["id"] for e, d in events if e == "throw"] == [t["id"] for t in got]
    assert events[-1][1] == {"job_id": job_id}
    poses = [d for e, d in events if e == "pose"]
    assert len(poses) >= 5, kinds
    L_um, L_fm = sim.athlete.upper_arm.length_m, sim.athlete.forearm.length_m
    for p in poses:
        assert p["shoulder"] == [0.0, 0.0, 0.0]
        assert np.linalg.norm(p["elbow"]) == pytest.approx(L_um, abs=1e-3)
        assert np.linalg.norm(np.subtract(p["wrist"], p["elbow"])) == pytest.approx(L_fm, abs=1e-3)
    assert all(b["t_s"] > a["t_s"] for a, b in zip(poses, poses[1:]))
    statuses = [d for e, d in events if e == "status"]
    assert any(s["state"] == "streaming" for s in statuses)

    # the stored stream is the session's file, verbatim, and the job analysed it like the upload
    wait_job_done(admin, job_id)
    detail = admin.ok("GET", f"/sessions/{sid}")
    assert detail["status"] == "analysed" and detail["n_throws"] == 2
    files = {f["name"]: f for f in detail["files"]}
    assert set(files) == {"live_stream.txt", "session.json"}
    assert files["live_stream.txt"]["sha256"] == hashlib.sha256(data).hexdigest()
    assert admin.get(f"/sessions/{sid}/files/live_stream.txt").content == data
    sj = json.loads(admin.get(f"/sessions/{sid}/files/session.json").content)
    assert sj["ball_mass_kg"] == 0.145 and sj["athlete"]["handedness"] == "right"   # a baseball: the default
    assert not (srv.data / "live" / f"{sid}.txt").exists()
    final = live_throws(admin, sid)
    assert {t["id"] for t in final}.isdisjoint(t["id"] for t in got)  # replaced by the job's
    assert not any(t["analysis_version"].endswith("(live)") for t in final)
    # the stream carries %.7g values, the upload's CSV %.9g: the same numbers to float32 precision
    assert_same_throws(final, ref, FS_HZ, rel=1e-4, samples=0)
    upload_detail = admin.ok("GET", f"/sessions/{up.json()['session']['id']}")
    for seg in ("upper_arm", "forearm"):
        np.testing.assert_allclose(detail["analysis"]["alignment"][seg]["R_seg_imu"],
                                   upload_detail["analysis"]["alignment"][seg]["R_seg_imu"], atol=1e-5)

    after = admin.ok("GET", f"/live/{sid}")
    assert after["state"] == "ended" and after["stats"]["received_bytes"] == len(data)
    assert sid not in [x["session"]["id"] for x in admin.ok("GET", "/live")["items"]]
    msg, code = refusal(srv, sid, {"Authorization": admin.client.headers["Authorization"]})
    assert code == 4410 and msg["status"] == 410
    assert admin.post(f"/live/{sid}/end").status_code == 410


def test_garbage_lines_are_counted_and_reported_and_never_stop_the_stream(srv, admin, teams):
    sim = sim_session(FS_HZ, 1, seed=31)
    athlete = make_athlete(admin, teams["red"]["team_id"], "noisy", sim)
    sid = admin.ok("POST", "/live", 201, json={"athlete_id": athlete["id"]})["session"]["id"]
    lines = stream_of(sim).splitlines(keepends=True)
    garbage = dict(BAD_LINES)
    kinds = [*garbage.values(), b"# a comment\n", b"   \r\n"]
    out, injected = [], []
    for i, line in enumerate(lines):
        if i and i % 211 == 0:
            g = kinds[len(injected) % len(kinds)]
            out.append(g)
            injected.append(g)
        out.append(line)
    data = b"".join(out)
    client = LiveClient.open(srv, sid, admin)
    half = len(data) // 2
    client.send_stream(data[:half], chunk=1000)  # lines span frames
    client.control({"type": "device", "state": "sideways"})
    client.ws.send("not json")
    client.control({"type": "reboot"})
    client.send_stream(data[half:], chunk=1777)
    stats = client.wait_acked(len(data))
    errors = client.of("error")
    assert len(errors) == 3 and "state" in errors[0]["detail"] and "JSON" in errors[1]["detail"] \
        and "reboot" in errors[2]["detail"]
    counts = {reason: injected.count(g) for reason, g in garbage.items()}
    counts["field_count"] += counts.pop("binary")
    assert all(n >= 2 for n in counts.values())
    wait_for(lambda: client.of("stats")[-1]["lines"] == data.count(b"\n"), 10, "the stats of every line")
    stats = client.of("stats")[-1]
    assert stats["malformed"] == counts
    assert stats["comments"] == injected.count(kinds[-2]) and stats["blank"] == injected.count(kinds[-1])
    assert stats["lines"] == stats["lines_ok"] + stats["comments"] + stats["blank"] + sum(counts.values())
    assert stats["lines_ok"] == len(lines) and stats["lost_samples"] == 0
    text_lines = data.split(b"\n")
    by_reason: dict = {}
    for ex in stats["examples"]:
        by_reason.setdefault(ex["reason"], []).append(ex)
        assert ex["excerpt"] == repr(text_lines[ex["line_no"] - 1][:48])[2:-1] + \
            ("…" if len(text_lines[ex["line_no"] - 1]) > 48 else "")
    assert {r: len(v) for r, v in by_reason.items()} == {r: min(n, 5) for r, n in counts.items()}
    assert [ex["line_no"] for ex in stats["examples"]] == sorted(ex["line_no"] for ex in stats["examples"])
    client.wait("throw", 1)  # the analysis went on through the garbage
    assert admin.ok("GET", f"/live/{sid}")["stats"]["malformed"] == counts
    client.close()


def test_two_live_sessions_at_once_do_not_mix(srv, admin, teams):
    """Two athletes of two teams stream at the same time; each session gets its own samples and throws."""
    sims = [sim_session(FS_HZ, 2, seed=41), sim_session(FS_HZ, 1, seed=42, handedness="left")]
    sids, clients, streams = [], [], []
    for k, (sim, team) in enumerate(zip(sims, ("red", "blue"))):
        athlete = make_athlete(admin, teams[team]["team_id"], f"pair {k}", sim)
        sids.append(admin.ok("POST", "/live", 201, json={"athlete_id": athlete["id"]})["session"]["id"])
        streams.append(stream_of(sim))
    events: list[list] = [[], []]
    stop = threading.Event()
    readers = [threading.Thread(target=sse_events, args=(srv, admin, sid, ev, stop), daemon=True)
               for sid, ev in zip(sids, events)]
    for r in readers:
        r.start()
    # the server subscribes a reader before it sends its first status event: only then may the throws come
    # (started at once, a fast sender's first throw could be published before a reader was listening)
    wait_for(lambda: all(any(e == "status" for e, _ in ev) for ev in events), 30, "both event streams to open")
    clients = [LiveClient.open(srv, sid, admin) for sid in sids]
    senders = [threading.Thread(target=c.send_stream, args=(d, 3000)) for c, d in zip(clients, streams)]
    for s in senders:
        s.start()
    for s in senders:
        s.join(60)
    for c, d in zip(clients, streams):
        c.wait_acked(len(d))
    expected = []
    for sim, data in zip(sims, streams):  # the same bytes analysed in-process
        # the server's live sessions hold a baseball unless told otherwise (issue 11)
        parser, an = LineParser(), LiveAnalyzer(sim.athlete, LiveSettings(analysis=AnalysisSettings(ball_mass_kg=0.145)))
        found = []
        for i in range(0, len(data), 3000):
            found += an.feed(parser.feed(data[i:i + 3000]))
        expected.append(found)
    assert [len(e) for e in expected] == [2, 1]
    for c, sid, sim, data, exp in zip(clients, sids, sims, streams, expected):
        c.wait("throw", len(exp))
        snap = admin.ok("GET", f"/live/{sid}")
        assert snap["stats"]["received_bytes"] == len(data) and snap["stats"]["lines_ok"] == data.count(b"\n")
        assert snap["stats"]["samples"]["upper_arm"] == sim.recording.upper_arm.n_samples
        got = live_throws(admin, sid)
        assert len(got) == len(exp) and all(t["session_id"] == sid for t in got)
        for t, th in zip(got, exp):
            ref = th.peaks["elbow_varus_torque_nm"].value
            assert t["peak_elbow_varus_torque_nm"] == pytest.approx(ref, rel=0.01)
            assert abs(t["start_s"] - th.start_s) <= 2 / FS_HZ
    # the two sessions' first throws differ by far more than the tolerance: a mix-up would show
    a, b = (live_throws(admin, sid)[0]["peak_elbow_varus_torque_nm"] for sid in sids)
    assert abs(a - b) > 0.05 * max(abs(a), abs(b))
    wait_for(lambda: all(sum(e == "throw" for e, _ in ev) == len(x) for ev, x in zip(events, expected)), 30,
             "the throw events of both sessions")
    for sid, ev in zip(sids, events):
        assert all(d["session_id"] == sid for e, d in ev if e == "throw")
        assert all(d["session"]["id"] == sid for e, d in ev if e == "status")
    stop.set()
    for c in clients:
        c.close()


def test_who_may_stream_and_what_is_refused(srv, admin, teams):
    red = teams["red"]
    sim = sim_session(FS_HZ, 1, seed=31)
    athlete = make_athlete(admin, red["team_id"], "guarded", sim)
    coach, staff, player = (login(srv, f"red-{r}@test") for r in ("coach", "staff", "player"))
    other_coach, other_player = login(srv, "blue-coach@test"), login(srv, "blue-player@test")
    sid = coach.ok("POST", "/live", 201, json={"athlete_id": athlete["id"]})["session"]["id"]
    bearer = lambda api: {"Authorization": api.client.headers["Authorization"]}  # noqa: E731

    msg, code = refusal(srv, sid)
    assert (code, msg["status"]) == (4401, 401) and "log in" in msg["detail"]
    assert refusal(srv, sid, {"Authorization": "Bearer nope"})[1] == 4401
    for api in (other_coach, other_player, player):  # another team's, and a player for someone else
        msg, code = refusal(srv, sid, bearer(api))
        assert (code, msg["status"]) == (4404, 404), msg
    msg, code = refusal(srv, sid, bearer(staff))  # sees the athlete, may not add to it
    assert (code, msg["status"]) == (4403, 403)
    assert refusal(srv, 999_999, bearer(coach))[1] == 4404

    # browser login: the cookie, with the server's own Origin
    browser = login(srv, "red-coach@test", mode="cookie")
    cookie = "; ".join(f"{k}={v}" for k, v in browser.client.cookies.items())
    msg, code = refusal(srv, sid, {"Cookie": cookie, "Origin": "http://evil.example"})
    assert (code, msg["status"]) == (4403, 403) and "Origin" in msg["detail"]
    assert refusal(srv, sid, {"Cookie": cookie})[1] == 4403
    first = LiveClient.open(srv, sid, headers={"Cookie": cookie, "Origin": srv.url})
    assert first.hello["received_bytes"] == 0
    msg, code = refusal(srv, sid, bearer(coach))  # one source at a time
    assert (code, msg["status"]) == (4409, 409) and "websocket" in msg["detail"]
    first.close()
    wait_for(lambda: admin.ok("GET", f"/live/{sid}")["source"] is None, 10, "the source to detach")
    LiveClient.open(srv, sid, coach).close()  # free again

    # a player streams for themselves only: their session by default, nobody else's
    mine = player.ok("POST", "/live", 201, json={})
    assert mine["session"]["athlete_id"] == red["athlete"]
    own = LiveClient.open(srv, mine["session"]["id"], player)
    assert own.hello["session_id"] == mine["session"]["id"]
    own.close()
    assert player.post("/live", json={"athlete_id": athlete["id"]}).status_code == 404
    assert other_player.get(f"/live/{sid}").status_code == 404
    assert other_coach.post(f"/live/{sid}/end").status_code == 404
    assert staff.post("/live", json={"athlete_id": athlete["id"]}).status_code == 403
    assert staff.get(f"/live/{sid}").status_code == 200

    # the server's serial ports: admins, coaches and staff; device paths only
    assert player.get("/live/ports").status_code == 403
    assert isinstance(staff.ok("GET", "/live/ports"), list)
    assert player.post(f"/live/{mine['session']['id']}/serial", json={"port": "/dev/null"}).status_code == 403
    assert player.post(f"/live/{sid}/serial", json={"port": "/dev/null"}).status_code == 404
    r = coach.post(f"/live/{sid}/serial", json={"port": "/dev/ttyUSB97"})
    assert r.status_code == 422 and r.json()["field"] == "port" and "no serial device at /dev/ttyUSB97" in \
        r.json()["detail"]
    r = coach.post(f"/live/{sid}/serial", json={"port": "socket://10.0.0.1:4000"})
    assert r.status_code == 422 and r.json()["field"] == "port"
    for terminal in ("/dev/tty", "/dev/pts/0"):  # never someone's keyboard
        r = coach.post(f"/live/{sid}/serial", json={"port": terminal})
        assert r.status_code == 422 and "THROWLAB_LIVE_SERIAL_PORTS" in r.json()["detail"]
    for escape in ("/dev/ttyUSB0/../pts/0", "/dev/ttyUSB/../../dev/tty", "/dev/ttyUSB0/./x"):  # "*" matches "/"
        r = coach.post(f"/live/{sid}/serial", json={"port": escape})
        assert r.status_code == 422 and "without '..'" in r.json()["detail"], escape
    r = coach.post(f"/live/{sid}/serial", json={"port": str(srv.db)})  # allowed here, but a plain file
    assert r.status_code == 422 and "not a serial device" in r.json()["detail"]
    assert coach.request("DELETE", f"/live/{sid}/serial").status_code == 422

    # bad input stores nothing
    n_sessions = admin.ok("GET", "/sessions", params={"limit": 500})["total"]
    r = coach.post("/live", json={"athlete_id": athlete["id"], "ball_mass_kg": 2})
    assert r.status_code == 422 and "ball_mass_kg" in r.text
    setup = coach.ok("POST", "/setups", 201, json={"athlete_id": athlete["id"], "date": "2024-05-01"})
    r = coach.post("/live", json={"athlete_id": athlete["id"], "setup_id": setup["id"]})
    assert r.status_code == 422 and r.json()["field"] == "setup_id" and "2024-05-01" in r.json()["detail"]
    # the day is the recording's own (its UTC offset kept): 2024-05-02 07:30 UTC is still the 1st in California
    r = coach.post("/live", json={"athlete_id": athlete["id"], "setup_id": setup["id"],
                                  "recorded_at": "2024-05-02T07:30:00Z"})
    assert r.status_code == 422 and "recorded on 2024-05-02" in r.json()["detail"]
    assert coach.post("/live", json={"athlete_id": 999_999}).status_code == 404
    assert coach.post("/live", json={"athlete_id": athlete["id"], "colour": "red"}).status_code == 422
    assert admin.ok("GET", "/sessions", params={"limit": 500})["total"] == n_sessions
    evening = coach.ok("POST", "/live", 201, json={"athlete_id": athlete["id"], "setup_id": setup["id"],
                                                   "recorded_at": "2024-05-01T23:30:00-08:00"})
    assert evening["session"]["setup_id"] == setup["id"] and evening["session"]["recorded_at"] == "2024-05-02T07:30:00Z"
    coach.ok("POST", f"/live/{evening['session']['id']}/end", 202)

    # a live session is not analysed while it streams; an uploaded session is not a live one
    r = coach.post(f"/sessions/{sid}/reanalyze")
    assert r.status_code == 409 and "end it first" in r.json()["detail"], r.text
    uploaded = [s for s in admin.ok("GET", "/sessions", params={"limit": 500})["items"] if s["source"] != "live"]
    if uploaded:
        assert admin.get(f"/live/{uploaded[0]['id']}").status_code == 404
    assert admin.ok("GET", "/sessions", params={"status": "live", "limit": 500})["total"] >= 2


def test_a_setups_sensor_calibrations_are_applied_live_and_kept_for_the_analysis(srv, admin, teams, bundles):
    """A live session with a sensor setup: the newest calibration of each of its sensors is applied to the
    stream (a 5 % gyroscope scale here) and stored as the session's calibration.json, so the live throws and
    the ended session's analysis equal an upload of the same bundle with that calibration.json."""
    from datetime import datetime, timezone

    from throwlab.motion.pipeline import analyze_session

    sim = sim_session(FS_HZ, 1, seed=31)
    team_id = teams["red"]["team_id"]
    athlete = make_athlete(admin, team_id, "calibrated", sim)
    scale = {"gyroscope": {"matrix": [[1.05, 0, 0], [0, 1.05, 0], [0, 0, 1.05]]}}
    cal = {}
    sensor_ids = {}
    for imu in ("upper_arm", "forearm"):
        sensor = admin.ok("POST", "/sensors", 201, json={"team_id": team_id, "serial": f"cal-{imu}"})
        admin.ok("POST", f"/sensors/{sensor['id']}/calibrations", 201, json={"accelerometer": {}})  # superseded
        admin.ok("POST", f"/sensors/{sensor['id']}/calibrations", 201, json=scale)
        cal[imu], sensor_ids[imu] = scale, sensor["id"]
    today = datetime.now(timezone.utc).date().isoformat()
    setup = admin.ok("POST", "/setups", 201, json={"athlete_id": athlete["id"], "date": today,
                                                   "upper_arm_sensor_id": sensor_ids["upper_arm"],
                                                   "forearm_sensor_id": sensor_ids["forearm"]})
    up = admin.upload_zip(athlete["id"], zip_bytes({**bundles(FS_HZ, 1, 31),
                                                    "calibration.json": json.dumps(cal).encode()}))
    assert up.status_code == 202, up.text
    wait_job_done(admin, up.json()["job"]["id"])
    ref = live_throws(admin, up.json()["session"]["id"])
    uncalibrated = analyze_session(sim.recording, sim.athlete).throws[0]

    sid = admin.ok("POST", "/live", 201, json={"athlete_id": athlete["id"], "setup_id": setup["id"]})["session"]["id"]
    client = LiveClient.open(srv, sid, admin)
    data = stream_of(sim)
    client.send_stream(data)
    client.wait_acked(len(data))
    client.wait("throw", 1)
    got = live_throws(admin, sid)
    assert_same_throws(got, ref, FS_HZ)
    raw_peak = uncalibrated.peaks["upper_arm_internal_rotation_dps"].value
    assert abs(got[0]["peak_ir_velocity_dps"] / raw_peak - 1) > 0.03  # the calibration mattered
    ended = admin.ok("POST", f"/live/{sid}/end", 202)
    wait_job_done(admin, ended["job"]["id"])
    assert json.loads(admin.get(f"/sessions/{sid}/files/calibration.json").content) == cal
    assert_same_throws(live_throws(admin, sid), ref, FS_HZ, rel=1e-4, samples=0)
    client.close()
