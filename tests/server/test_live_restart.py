"""A live server killed (SIGKILL) mid-stream keeps every acknowledged byte; the restarted server resumes the
session where its file ends (throws stored before the kill are not stored twice), a clean stop (SIGTERM)
with an open event stream and websocket closes everything promptly, and the session can be ended."""

from __future__ import annotations

import threading
import time

from websockets.exceptions import ConnectionClosed

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, Api, ServerProcess, wait_for, zip_bytes
from .live_support import (LiveClient, assert_same_throws, live_throws, make_athlete, sim_session, sse_events,
                           stream_of, uploaded_throws, wait_job_done)

FS_HZ = 250.0


def test_killed_mid_stream_then_resumed_and_ended(tmp_path, bundles):
    srv = ServerProcess(tmp_path / "server").start()
    try:
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "night shift"})
        sim = sim_session(FS_HZ, 2, seed=61)
        athlete = make_athlete(admin, team["id"], "resumer", sim)
        ref = uploaded_throws(admin, athlete["id"], zip_bytes(bundles(FS_HZ, 2, 61)))
        assert len(ref) == 2
        sid = admin.ok("POST", "/live", 201, json={"athlete_id": athlete["id"]})["session"]["id"]
        data = stream_of(sim)
        path = srv.data / "live" / f"{sid}.txt"

        # up to just after the first throw's end: stored live
        first_end = ref[0]["end_s"] + 2.0
        cut = data.find(b"\nupper_arm,", int(len(data) * first_end / sim.recording.upper_arm.t_s[-1])) + 1
        client = LiveClient.open(srv, sid, admin)
        client.send_stream(data[:cut])
        client.wait_acked(cut)
        client.wait("throw", 1)
        assert [t["index"] for t in live_throws(admin, sid)] == [0]

        # the rest goes out in small pieces; the server dies in the middle (kill -9)
        sent = [cut]

        def send_rest() -> None:
            try:
                for i in range(cut, len(data), 2000):
                    client.ws.send(data[i:i + 2000])
                    sent[0] = min(i + 2000, len(data))
                    time.sleep(0.004)
            except (ConnectionClosed, OSError):
                pass

        sender = threading.Thread(target=send_rest, daemon=True)
        sender.start()
        wait_for(lambda: client.acked() > cut + 100_000, 30, "acknowledgements of the rest")
        srv.kill()
        sender.join(10)
        acked = client.acked()
        assert acked < len(data), "the stream ended before the kill; nothing was tested"
        stored = path.read_bytes()
        assert len(stored) >= acked  # every acknowledged byte is on disk ...
        assert stored == data[:len(stored)]  # ... verbatim, in order, nothing else

        srv.start()
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        snap = admin.ok("GET", f"/live/{sid}")
        assert snap["state"] == "idle" and snap["session"]["status"] == "live" and snap["throws"] == 1
        assert snap["stats"]["received_bytes"] == len(stored)
        assert sid in [x["session"]["id"] for x in admin.ok("GET", "/live")["items"]]

        # resume: the hello says where the file ends; the rest follows from there
        client = LiveClient.open(srv, sid, admin)
        assert client.hello["received_bytes"] == len(stored)
        client.send_stream(data[len(stored):])
        client.wait_acked(len(data))
        wait_for(lambda: len(live_throws(admin, sid)) == 2, 30, "the second throw")
        got = live_throws(admin, sid)
        assert [t["index"] for t in got] == [0, 1]  # the first throw was not stored again
        assert_same_throws(got, ref, FS_HZ)
        assert path.read_bytes() == data
        st = admin.ok("GET", f"/live/{sid}")["stats"]
        assert st["lines_ok"] == st["lines"] == data.count(b"\n") and st["received_bytes"] == len(data)

        # a clean stop with a websocket and an event stream open: both end, the server exits promptly
        events: list = []
        stop = threading.Event()
        reader = threading.Thread(target=sse_events, args=(srv, admin, sid, events, stop), daemon=True)
        reader.start()
        wait_for(lambda: events, 30, "the event stream")
        t0 = time.monotonic()
        srv.stop()
        # uvicorn exits by re-raising the SIGTERM it handled (-15) after a graceful shutdown; -9 would mean the
        # stop timed out and the test harness had to kill it
        assert srv.proc.returncode in (0, -15), srv.log.read_text()[-3000:]
        assert time.monotonic() - t0 < 15
        assert client.closed.wait(10) and client.close_code == 1012
        reader.join(10)
        assert not reader.is_alive()
        assert path.read_bytes() == data

        srv.start()
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        ended = admin.ok("POST", f"/live/{sid}/end", 202)  # ended without a source attaching first
        wait_job_done(admin, ended["job"]["id"])
        assert admin.get(f"/sessions/{sid}/files/live_stream.txt").content == data
        final = live_throws(admin, sid)
        assert_same_throws(final, ref, FS_HZ, rel=1e-4, samples=0)
        assert not path.exists()
        snap = admin.ok("GET", f"/live/{sid}")
        assert snap["state"] == "ended" and snap["stats"]["lines_ok"] == data.count(b"\n")
    finally:
        srv.stop()


def test_a_full_disk_is_reported_and_nothing_unstored_is_acknowledged(tmp_path):
    """The server's files may not grow past 1 MB (RLIMIT_FSIZE, inherited by the server process: its writes
    then fail with EFBIG, as on a full disk). The stream stops with an error, only stored bytes were
    acknowledged, and a source attaching later resumes from what is on disk."""
    import resource

    limit = 1_000_000
    srv = ServerProcess(tmp_path / "server")
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    try:
        srv.start()
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    try:
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "full"})
        sim = sim_session(FS_HZ, 2, seed=21)
        athlete = make_athlete(admin, team["id"], "too much", sim)
        sid = admin.ok("POST", "/live", 201, json={"athlete_id": athlete["id"]})["session"]["id"]
        data = stream_of(sim)
        assert len(data) > 1.5 * limit
        client = LiveClient.open(srv, sid, admin)
        try:
            client.send_stream(data)
        except (ConnectionClosed, OSError):
            pass
        assert client.closed.wait(30) and client.close_code == 1011
        err = client.of("error")[-1]
        assert err["status"] == 503 and "could not store" in err["detail"]
        stored = (srv.data / "live" / f"{sid}.txt").read_bytes()
        assert client.acked() <= len(stored) <= limit
        assert stored == data[:len(stored)]
        snap = admin.ok("GET", f"/live/{sid}")
        assert "could not store" in snap["last_error"] and snap["stats"]["received_bytes"] <= len(stored)
        again = LiveClient.open(srv, sid, admin)  # reloaded from the file: resume from its end
        assert again.hello["received_bytes"] == len(stored)
        again.close()
    finally:
        srv.stop()
