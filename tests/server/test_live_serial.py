"""A server-side serial source on a real pseudo-terminal: a simulated device writes a whole session at its
real rate (250 Hz, ~27 s) to a live session that the server reads from "its" serial port; mid-session the
device is unplugged (a line half sent, the path gone) and plugged back in.

The device is the master side of ``pty.openpty()`` (the Pty pattern of tests/live/test_serial.py); the server
opens the slave through a symlink, as it opens any serial device.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from tests.live.pty_device import Pty
from throwlab.live.protocol import DEVICE_MARKER
from throwlab.live.protocol import recording_to_lines

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, Api, ServerProcess, wait_for, zip_bytes
from .live_support import (assert_same_throws, live_throws, make_athlete, sim_session, uploaded_throws,
                           wait_job_done)

FS_HZ = 250.0
UNPLUG_AT_S = 15.0  # in the still between the alignment trial and the throw (device time)


class Device:
    """Writes a recording's protocol lines at their real rate; lines due while unplugged are never written."""

    def __init__(self, rec, speed: float = 1.0) -> None:
        self.lines = list(recording_to_lines(rec.upper_arm, rec.forearm))
        self.t_s = np.sort(np.concatenate([rec.upper_arm.t_s, rec.forearm.t_s]), kind="stable")
        self.speed = speed
        self.next = 0
        self.t0 = time.monotonic()

    def due(self) -> int:
        return int(np.searchsorted(self.t_s, (time.monotonic() - self.t0) * self.speed, side="right"))

    def resume(self) -> None:
        """Go on from the next line as if no time had passed (a device that waited)."""
        self.t0 = time.monotonic() - self.t_s[self.next] / self.speed

    def stream(self, port: Pty, until_s: float) -> bytes:
        out = bytearray()
        end = int(np.searchsorted(self.t_s, until_s, side="right"))
        while self.next < end:
            upto = min(self.due(), end)
            chunk = b"".join(self.lines[self.next:upto])
            if chunk:
                port.write(chunk)
                out += chunk
            self.next = upto
            time.sleep(0.005)
        return bytes(out)

    def skip_to_now(self) -> list[int]:
        upto = self.due()
        skipped = list(range(self.next, upto))
        self.next = max(self.next, upto)
        return skipped


@pytest.fixture(scope="module")
def ports(tmp_path_factory) -> Path:
    """The folder of the device links (the only ports the server may open)."""
    return tmp_path_factory.mktemp("ports")


@pytest.fixture(scope="module")
def srv(tmp_path_factory, ports):
    s = ServerProcess(tmp_path_factory.mktemp("live-serial"), THROWLAB_LIVE_SERIAL_PORTS=f"{ports}/tty*").start()
    yield s
    s.stop()


def test_serial_port_at_real_rate_with_unplug_and_replug(srv, ports, bundles):
    admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
    team = admin.ok("POST", "/teams", 201, json={"name": "bullpen"})
    sim = sim_session(FS_HZ, 1, seed=51)
    athlete = make_athlete(admin, team["id"], "on the wire", sim)
    ref = uploaded_throws(admin, athlete["id"], zip_bytes(bundles(FS_HZ, 1, 51)))
    assert len(ref) == 1

    sid = admin.ok("POST", "/live", 201, json={"athlete_id": athlete["id"]})["session"]["id"]
    link = ports / "ttyIMU"
    port = Pty(link)
    snap = admin.ok("POST", f"/live/{sid}/serial", json={"port": str(link), "baudrate": 921600})
    assert snap["source"] == f"serial:{link}" and snap["state"] == "streaming"
    live = lambda: admin.ok("GET", f"/live/{sid}")  # noqa: E731
    wait_for(lambda: live()["device"] == "connected", 10, "the server to open the port")
    r = admin.post(f"/live/{sid}/serial", json={"port": str(link)})
    assert r.status_code == 409  # one source at a time

    device = Device(sim.recording)
    sent = device.stream(port, until_s=UNPLUG_AT_S)
    wait_for(lambda: live()["stats"]["received_bytes"] == len(sent), 10, "every byte before the unplug")
    cut = device.next
    half = device.lines[cut][:25]  # the next line, cut off by the unplug
    device.next += 1
    port.write(half)
    wait_for(lambda: live()["stats"]["received_bytes"] == len(sent) + len(half), 10, "the half line")
    port.unplug()
    wait_for(lambda: live()["device"] in ("disconnected", "reconnecting"), 10, "the unplug to be noticed")
    gone = live()
    assert gone["state"] == "streaming" and gone["source"] == f"serial:{link}"  # it keeps trying
    time.sleep(0.6)
    port = Pty(link)
    wait_for(lambda: live()["device"] == "connected", 10, "the reconnect")
    skipped = [cut] + device.skip_to_now()  # the cut line's sample and those due while unplugged
    after = device.stream(port, until_s=1e9)
    expected = sent + half + DEVICE_MARKER + after
    wait_for(lambda: live()["stats"]["received_bytes"] == len(expected), 20, "every byte after the replug")
    stored = (srv.data / "live" / f"{sid}.txt").read_bytes()
    assert stored == expected  # every byte the device wrote, verbatim, and where it went away

    st = live()["stats"]
    assert st["malformed"] == {"truncated_by_disconnect": 1}
    assert st["examples"][0]["excerpt"] == half.decode()
    assert len(skipped) > 100 and st["lost_samples"] == len(skipped) and st["clock_restarts"] == 0
    assert st["lines_ok"] == len(device.lines) - len(skipped)
    wait_for(lambda: live_throws(admin, sid), 20, "the live throw")
    assert_same_throws(live_throws(admin, sid), ref, FS_HZ)

    snap = admin.ok("DELETE", f"/live/{sid}/serial")
    assert snap["source"] is None and snap["state"] == "idle"
    port.unplug()
    ended = admin.ok("POST", f"/live/{sid}/end", 202)
    wait_job_done(admin, ended["job"]["id"])
    # stopping the port closed the device's stream: the file ends with the marker too
    assert admin.get(f"/sessions/{sid}/files/live_stream.txt").content == expected + DEVICE_MARKER
    final = live_throws(admin, sid)
    assert_same_throws(final, ref, FS_HZ)


def test_a_restarted_server_opens_the_serial_port_again_by_itself(tmp_path, ports, bundles):
    """The server dies (kill -9) while its serial source streams: started again, it re-opens the port by itself
    and the session goes on (nothing before the crash lost, the break marked). A source stopped on purpose is
    not restarted; nor is one whose port the server may no longer open."""
    srv = ServerProcess(tmp_path / "server", THROWLAB_LIVE_SERIAL_PORTS=f"{ports}/tty*").start()
    try:
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "night bullpen"})
        sim = sim_session(FS_HZ, 1, seed=51)
        athlete = make_athlete(admin, team["id"], "restarted", sim)
        ref = uploaded_throws(admin, athlete["id"], zip_bytes(bundles(FS_HZ, 1, 51)))
        sid = admin.ok("POST", "/live", 201, json={"athlete_id": athlete["id"]})["session"]["id"]
        link = ports / "ttyRESUME"
        port = Pty(link)
        admin.ok("POST", f"/live/{sid}/serial", json={"port": str(link), "baudrate": 115200})
        live = lambda: admin.ok("GET", f"/live/{sid}")  # noqa: E731
        wait_for(lambda: live()["device"] == "connected", 10, "the server to open the port")
        device = Device(sim.recording, speed=4.0)
        sent = device.stream(port, until_s=UNPLUG_AT_S)
        wait_for(lambda: live()["stats"]["received_bytes"] == len(sent), 10, "every byte before the crash")

        srv.kill()
        srv.start()
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        wait_for(lambda: live()["device"] == "connected", 20, "the restarted server to re-open the port")
        snap = live()
        assert snap["source"] == f"serial:{link}" and snap["state"] == "streaming"
        device.resume()
        after = device.stream(port, until_s=1e9)
        expected = sent + DEVICE_MARKER + after
        wait_for(lambda: live()["stats"]["received_bytes"] == len(expected), 20, "every byte after the restart")
        assert (srv.data / "live" / f"{sid}.txt").read_bytes() == expected
        wait_for(lambda: live_throws(admin, sid), 20, "the live throw")
        assert_same_throws(live_throws(admin, sid), ref, FS_HZ)

        # stopped on purpose: a restart leaves it stopped
        admin.ok("DELETE", f"/live/{sid}/serial")
        srv.stop()
        srv.start()
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)  # remembered sources restart before the server answers
        assert live()["source"] is None and live()["state"] == "idle"

        # a port the server may no longer open is not re-opened (and forgotten, with a warning in the log)
        admin.ok("POST", f"/live/{sid}/serial", json={"port": str(link), "baudrate": 115200})
        wait_for(lambda: live()["device"] == "connected", 10, "the port again")
        other = admin.ok("POST", "/live", 201, json={"athlete_id": athlete["id"]})["session"]["id"]
        r = admin.post(f"/live/{other}/serial", json={"port": str(link)})  # one session per port
        assert r.status_code == 409 and f"already streaming into live session {sid}" in r.json()["detail"]
        alias = ports / "ttyALIAS"  # another name of the same device (as /dev/serial/by-id/… is of /dev/ttyUSB0)
        alias.symlink_to(link)
        r = admin.post(f"/live/{other}/serial", json={"port": str(alias)})
        assert r.status_code == 409 and f"already streaming into live session {sid}" in r.json()["detail"]
        alias.unlink()
        srv.kill()
        srv.extra_env["THROWLAB_LIVE_SERIAL_PORTS"] = "/dev/ttyUSB*"
        srv.start()
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        assert "not restarting its serial source" in srv.log.read_text() and live()["source"] is None
        port.unplug()
        ended = admin.ok("POST", f"/live/{sid}/end", 202)
        wait_job_done(admin, ended["job"]["id"])
        assert_same_throws(live_throws(admin, sid), ref, FS_HZ)
    finally:
        srv.stop()
