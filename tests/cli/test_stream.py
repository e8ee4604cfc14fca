"""``throwlab stream``: the outbox's bookkeeping, then the command as a subprocess against a real server.

The outbox (what the server should store, numbered in the server's stream offsets) is checked against a
model of the server's raw stream file through random breaks: whatever prefix the server kept, the bytes
resent after the hello complete it exactly, never twice.

End to end: a real uvicorn server (``tests/server/conftest.py``), ``throwlab stream`` as a subprocess, and a
simulated device on a real pseudo-terminal writing a simulated 250 Hz session at its real rate with bad
lines mixed in. During the session the server is killed (-9) and started again on the same port and data
folder, and the device is unplugged (half a line sent) and plugged back in. The throws the command prints,
the throws stored live and after the end's analysis job match an upload of the same samples, and the raw
stream the server keeps is byte for byte what the device wrote plus the server's disconnect markers.
"""

from __future__ import annotations

import fcntl
import json
import os
import pty
import random
import re
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.live.pty_device import Pty as BasePty
from throwlab.cli_stream import DEVICE_MARKER, Outbox, marker_size
from throwlab.formats.bundle import write_bundle
from throwlab.live import recording_to_lines
from throwlab.motion.recording import ArmRecording, ImuRecording
from throwlab.motion.simulate import SimulationSettings, simulate_session

from ..server import conftest as server_conftest
from ..server.conftest import ADMIN_EMAIL, ADMIN_PASSWORD, PASSWORD, Api, ServerProcess, make_users, wait_for

CMD = [sys.executable, "-m", "throwlab", "stream"]
FS_HZ = 250.0
SEED = 95
PEAKS = ("peak_elbow_varus_torque_nm", "peak_shoulder_ir_torque_nm", "peak_ir_velocity_dps",
         "peak_elbow_extension_dps", "peak_pronation_dps", "peak_elbow_force_n", "peak_forearm_speed_dps")


# -------------------------------------------------------------------------------------------- the outbox


def _server_apply(frames, stored: bytearray, frame_ends: list[int]) -> None:
    """What the server does with each frame: bytes appended verbatim; a device disconnect appends the marker."""
    for f in frames:
        if isinstance(f, bytes):
            stored += f
        elif f["state"] == "disconnected":
            stored += DEVICE_MARKER
        frame_ends.append(len(stored))


@pytest.mark.parametrize("spill", [False, True], ids=["in memory", "spilled to the local copy"])
@pytest.mark.parametrize("seed", range(40))
def test_outbox_resends_exactly_what_the_server_lost(seed, spill):
    """…also when it holds at most ~700 bytes in memory and reads the rest back from the local copy."""
    rng = random.Random(seed)
    lines = [f"upper_arm,{i},{i / 1000:.6f},1,2,3,4,5,6\n".encode() for i in range(3000)]
    copy = bytearray()  # the local copy (--save): data and markers, as LocalCopy writes them
    copy_fails_at = rng.choice([None, 20_000, 60_000]) if spill else None  # stream bytes when the copy stops
    outbox = Outbox(acked=0, read_back=(lambda p, n: bytes(copy[p:p + n])) if spill else None, max_memory_bytes=700)
    most = 0
    expected = bytearray()       # the stream as the server must end up holding it
    stored = bytearray()         # the server's file
    frame_ends = [0]             # file lengths after each frame (a crash keeps a whole number of frames)
    i = 0
    while i < len(lines) or outbox.has_unsent():
        r = rng.random()
        if r < 0.5 and i < len(lines):  # the serial port gives some bytes, sometimes a cut-off line
            n = rng.randint(1, 40)
            chunk = b"".join(lines[i:i + n])
            i += n
            if rng.random() < 0.05:
                chunk = chunk[:rng.randint(1, len(chunk) - 1)]
            if copy_fails_at is not None and len(expected) >= copy_fails_at:  # a full disk: no more copying
                outbox.add_data(chunk, None)
            else:
                outbox.add_data(chunk, len(copy))
                copy += chunk
            expected += chunk
            most = max(most, outbox.memory_bytes - len(chunk))
        elif r < 0.56:  # the device goes or comes back
            state = rng.choice(["connected", "disconnected"])
            outbox.add_device(state, "test")
            expected += DEVICE_MARKER[:marker_size(state)]
            if copy_fails_at is None or len(expected) < copy_fails_at:
                copy += DEVICE_MARKER[:marker_size(state)]
        elif r < 0.85:  # the sender runs
            _server_apply(outbox.take(max_frame=rng.choice([64, 512, 4096]), max_total=rng.choice([300, 1 << 22])),
                          stored, frame_ends)
            assert bytes(stored) == bytes(expected[:len(stored)])
            if rng.random() < 0.5:  # the server acknowledges what it holds (or an older count)
                outbox.acknowledge(rng.choice(frame_ends[-3:]))
        else:  # the connection breaks; the server kept some whole frames (at least what it acknowledged)
            keep = rng.choice([e for e in frame_ends if e >= outbox.acked])
            del stored[keep:]
            frame_ends = [e for e in frame_ends if e <= keep]
            resend = outbox.rewind(len(stored))
            assert resend == len(expected) - len(stored)
        assert outbox.end == len(expected)
    _server_apply(outbox.take(4096), stored, frame_ends)
    assert bytes(stored) == bytes(expected)
    assert not outbox.warnings
    if spill and copy_fails_at is None:  # bounded: what one add brings on top of the cap
        assert most <= 700
    else:
        assert most > 700  # (the scenario does hold more than the cap unacknowledged)


def test_outbox_frames_end_at_line_ends():
    outbox = Outbox(acked=100)
    data = b"".join(f"forearm,,{i / 1000:.6f},1,2,3,4,5,6\n".encode() for i in range(2000))
    outbox.add_data(data)
    frames = outbox.take(max_frame=4096)
    assert b"".join(frames) == data
    assert all(len(f) <= 4096 and f.endswith(b"\n") for f in frames)
    outbox.acknowledge(100 + len(data))
    assert outbox.unacked_bytes == 0 and not outbox.has_unsent()
    # a server that lost acknowledged bytes is reported, and the stream goes on from what it holds
    outbox.add_data(b"UA,,99,1,2,3,4,5,6\n")
    assert outbox.rewind(50) == len(b"UA,,99,1,2,3,4,5,6\n")
    assert outbox.warnings and "lost bytes it had acknowledged" in outbox.warnings[0]
    assert outbox.take(4096) == [b"UA,,99,1,2,3,4,5,6\n"]


# ------------------------------------------------------------------------------------------- the device


class Pty(BasePty):
    """The shared pty device (tests/live/pty_device.py), and a wait for the reader to take what was written."""

    def wait_read(self, timeout: float = 10.0) -> None:
        """Until the reader (``throwlab stream``) has taken every byte written: the slave's input queue is
        empty twice 50 ms apart (the kernel moves written bytes into that queue asynchronously, so one empty
        reading can come before the last bytes arrive)."""
        def empty() -> bool:
            return struct.unpack("i", fcntl.ioctl(self.slave, termios.FIONREAD, b"\0\0\0\0"))[0] == 0

        wait_for(lambda: empty() and (time.sleep(0.05) or empty()), timeout, "the reader to take the bytes written",
                 interval=0.01)


class Cli:
    """``throwlab stream`` as a subprocess; its stdout and stderr lines collected as they come."""

    def __init__(self, args: list[str], env: dict[str, str]) -> None:
        self.proc = subprocess.Popen([*CMD, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=env, start_new_session=True)
        self.out: list[str] = []
        self.err: list[str] = []
        self._cond = threading.Condition()
        self._readers = [threading.Thread(target=self._read, args=(f, lines), daemon=True)
                         for f, lines in ((self.proc.stdout, self.out), (self.proc.stderr, self.err))]
        for t in self._readers:
            t.start()

    def _read(self, f, lines: list[str]) -> None:
        for line in f:
            with self._cond:
                lines.append(line.rstrip("\n"))
                self._cond.notify_all()

    def count(self, lines: list[str], text: str) -> int:
        return sum(text in line for line in lines)

    def wait_line(self, lines: list[str], text: str, n: int = 1, timeout: float = 20.0) -> None:
        with self._cond:
            ok = self._cond.wait_for(lambda: self.count(lines, text) >= n or self.proc.poll() is not None, timeout)
        assert ok and self.count(lines, text) >= n, (f"waited {timeout:.0f} s for {n}× {text!r}\nstdout:\n"
                                                     + "\n".join(self.out) + "\nstderr:\n" + "\n".join(self.err))

    def finish(self, timeout: float = 60.0) -> int:
        code = self.proc.wait(timeout=timeout)
        for t in self._readers:
            t.join(5.0)
        return code

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


class Device(threading.Thread):
    """Writes a recording's lines at their real rate (sample time = time since it started) into a pty, with
    bad lines mixed in; unplugged once at ``unplug_at_s`` for ``unplugged_s`` with half a line sent.

    After the replug it waits for ``throwlab stream`` to report the device connected again before writing
    (lines whose time passed meanwhile are lost, as with a real receiver that was away)."""

    def __init__(self, rec: ArmRecording, link: Path, inject: dict[int, bytes], unplug_at_s: float,
                 unplugged_s: float, reconnected) -> None:
        super().__init__(daemon=True)
        self.lines = list(recording_to_lines(rec.upper_arm, rec.forearm))
        self.t_s = np.concatenate([rec.upper_arm.t_s, rec.forearm.t_s])
        self.t_s.sort(kind="stable")  # the lines' order: one clock, upper arm first at each instant
        self.link, self.inject = link, inject
        self.unplug_at_s, self.unplugged_s, self.reconnected = unplug_at_s, unplugged_s, reconnected
        self.port = Pty(link)
        self.before = bytearray()   # written before the unplug, the half line included
        self.after = bytearray()    # written after the replug
        self.lost: list[int] = []   # line indices never written whole
        self.error: BaseException | None = None
        self.t0 = 0.0

    def due(self) -> int:
        return int(np.searchsorted(self.t_s, time.monotonic() - self.t0, side="right"))

    def _write(self, lo: int, hi: int, out: bytearray) -> None:
        chunk = bytearray()
        for i in range(lo, hi):
            chunk += self.inject.get(i, b"") + self.lines[i]
        if chunk:
            self.port.write(bytes(chunk))
            out += chunk

    def run(self) -> None:
        try:
            self._run()
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            self.error = exc

    def _run(self) -> None:
        self.t0 = time.monotonic()
        i, n, out, unplugged = 0, len(self.lines), self.before, False
        while i < n:
            if not unplugged and time.monotonic() - self.t0 >= self.unplug_at_s:
                unplugged = True
                upto = min(self.due(), n)
                upto += upto % 2  # the cut line is an upper-arm line: whole instants are lost
                self._write(i, upto, out)
                half = self.lines[upto][:25]
                self.port.write(half)
                out += half
                self.port.wait_read()  # the half line has reached the reader before the cable goes
                self.port.unplug()
                time.sleep(self.unplugged_s)
                self.port = Pty(self.link)
                assert self.reconnected(), "throwlab stream did not reopen the replugged device"
                i = max(self.due(), upto + 2)
                self.lost = list(range(upto, i))
                out = self.after
                continue
            upto = min(self.due(), n)
            self._write(i, upto, out)
            i = upto
            time.sleep(0.005)

    def unplug_for_good(self) -> None:
        self.port.unplug()


def _keep(imu: ImuRecording, keep: np.ndarray) -> ImuRecording:
    return ImuRecording(imu.t_s[keep], imu.gyr_rps[keep], imu.acc_mps2[keep],
                        None if imu.mag_ut is None else imu.mag_ut[keep])


def _printed_throws(lines: list[str]) -> dict[int, dict[str, float]]:
    """The throw lines ``throwlab stream`` printed: index → the printed numbers."""
    out = {}
    for line in lines:
        tok = line.split()
        if len(tok) >= 7 and tok[0] == "throw" and tok[1] != "#":
            out[int(tok[1])] = {"start_s": float(tok[2]), "peak_elbow_varus_torque_nm": float(tok[3]),
                                "peak_shoulder_ir_torque_nm": float(tok[4]), "peak_ir_velocity_dps": float(tok[5]),
                                "quality": tok[6]}
    return out


def _assert_peaks_match(got: dict, ref: dict, keys, what: str) -> None:
    for k in keys:
        assert got[k] == pytest.approx(ref[k], rel=0.01), f"{what}: {k} {got[k]} vs upload {ref[k]}"


# -------------------------------------------------------------------------------------------- the server


@pytest.fixture(scope="module")
def live_server(tmp_path_factory):
    s = ServerProcess(tmp_path_factory.mktemp("stream-server")).start()
    yield s
    s.kill()
    s.stop()


@pytest.fixture(scope="module")
def coach(live_server):
    """A coach of a new team with a bearer token, and the athlete they stream for."""
    admin = Api(live_server, ADMIN_EMAIL, ADMIN_PASSWORD)
    team = admin.ok("POST", "/teams", 201, json={"name": "Stream"})
    ids = make_users(admin, team["id"], "stream")
    api = Api(live_server, "stream-coach@test", PASSWORD)
    api.athlete_id = ids["athlete"]
    api.token = api.client.headers["Authorization"].split()[1]
    return api


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "THROWLAB_TOKEN"}
    env.update(extra)
    return env


def _restart_same_port(server: ServerProcess, monkeypatch) -> None:
    """kill -9 the server, start it again on the same port and files (the client keeps its URL)."""
    port = server.port
    server.kill()
    with monkeypatch.context() as m:
        m.setattr(server_conftest, "free_port", lambda: port)
        server.start()


# ------------------------------------------------------------------------------------------------ tests


def test_help_says_how_to_stream_and_where_the_token_comes_from():
    r = subprocess.run([*CMD, "--help"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0
    for needle in ("--serial", "--athlete", "example:", "throwlab stream --serial /dev/ttyUSB0",
                   "docs/live_protocol.md", "POST /api/v1/auth/tokens", "THROWLAB_TOKEN", "Ctrl+C"):
        assert needle in r.stdout, needle


def test_bad_or_missing_token_exits_2_with_a_clear_message(live_server, coach, tmp_path):
    before = coach.ok("GET", "/live")["items"]
    args = ["--serial", str(tmp_path / "ttyNone"), "--athlete", str(coach.athlete_id), "--server", live_server.url]
    r = subprocess.run([*CMD, *args, "--token", "tl_not-a-token"], capture_output=True, text=True, timeout=60,
                       env=_env())
    assert r.returncode == 2, r.stderr
    assert "refused the token" in r.stderr and "POST /api/v1/auth/tokens" in r.stderr
    assert "Traceback" not in r.stderr
    r = subprocess.run([*CMD, *args], capture_output=True, text=True, timeout=60, env=_env())
    assert r.returncode == 2 and "no token" in r.stderr and "THROWLAB_TOKEN" in r.stderr
    r = subprocess.run([*CMD, *args, "--ball-mass", "3"], capture_output=True, text=True, timeout=60,
                       env=_env(THROWLAB_TOKEN=coach.token))
    assert r.returncode == 2 and "--ball-mass" in r.stderr
    r = subprocess.run([*CMD, *args[:2], "--athlete", "99999", "--server", live_server.url], capture_output=True,
                       text=True, timeout=60, env=_env(THROWLAB_TOKEN=coach.token))
    assert r.returncode == 2 and "404" in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "live_stream.txt").write_bytes(b"upper_arm,1,0.0,0,0,0,0,0,1\n")
    r = subprocess.run([*CMD, *args, "--save", str(tmp_path / "old")], capture_output=True, text=True, timeout=60,
                       env=_env(THROWLAB_TOKEN=coach.token))
    assert r.returncode == 2 and "already holds a live_stream.txt" in r.stderr and "--resume" in r.stderr
    (tmp_path / "file").write_text("x")
    r = subprocess.run([*CMD, *args, "--save", str(tmp_path / "file")], capture_output=True, text=True, timeout=60,
                       env=_env(THROWLAB_TOKEN=coach.token))
    assert r.returncode == 2 and "not a folder" in r.stderr
    assert coach.ok("GET", "/live")["items"] == before  # nothing was created


def test_stream_through_a_server_restart_and_an_unplug(live_server, coach, tmp_path, monkeypatch):
    sim = simulate_session(SimulationSettings(fs_hz=FS_HZ, n_throws=2, seed=SEED))
    rec = sim.recording
    garbage = [b"upper_arm,1,0.5,1,2\n", b"wrist,,0.5,1,2,3,4,5,6\n", b"forearm,,0.5,1,2,three,4,5,6\n",
               b"FA,,0.5,nan,2,3,4,5,6\n", b"UA,-4,0.5,1,2,3,4,5,6\n", b"\x00\xff\xfe\x13garbage\n",
               b"# firmware 1.2.3\n"]
    reasons = ["field_count", "unknown_sensor", "not_a_number", "not_finite", "bad_seq", "field_count", None]
    # the server restarts during the alignment trial; the unplug falls in the still after the first throw
    # (its window ends at 23.8 s, the next move starts after 26.2 s)
    unplug_at_s, kill_at_s = 24.3, 6.0
    n_lines = 2 * rec.upper_arm.n_samples
    spots = [i for i in range(7, n_lines, 311) if abs(i / (2 * FS_HZ) - unplug_at_s) > 2.5]
    inject = {i: garbage[k % len(garbage)] for k, i in enumerate(spots)}

    link = tmp_path / "ttyIMU"
    copy = tmp_path / "copy"
    cli = Cli(["--serial", str(link), "--athlete", str(coach.athlete_id), "--server", live_server.url,
               "--ball-mass", "0.145", "--save", str(copy)], _env(THROWLAB_TOKEN=coach.token))
    device = Device(rec, link, inject, unplug_at_s, 0.4,
                    reconnected=lambda: cli.wait_line(cli.err, "device connected:", 2) or True)
    try:
        cli.wait_line(cli.err, "device connected:", 1)
        sid = int(re.search(r"live session (\d+) created", "\n".join(cli.err)).group(1))
        device.start()
        while time.monotonic() - device.t0 < kill_at_s:
            time.sleep(0.05)
        _restart_same_port(live_server, monkeypatch)  # the device goes on writing meanwhile
        cli.wait_line(cli.err, "server connection restored", 1, timeout=30)
        device.join(timeout=90)
        assert not device.is_alive() and device.error is None, device.error
        cli.wait_line(cli.out, "throw ", 3, timeout=30)  # the header and two throws

        # the reference: the same samples (without those lost while unplugged) uploaded as a bundle
        keep = np.ones(rec.upper_arm.n_samples, dtype=bool)
        keep[[i // 2 for i in device.lost]] = False
        bundle = tmp_path / "same.zip"
        write_bundle(bundle, ArmRecording(_keep(rec.upper_arm, keep), _keep(rec.forearm, keep)), ball_mass_kg=0.145)
        up = coach.upload_zip(coach.athlete_id, bundle.read_bytes())
        assert up.status_code == 202, up.text
        assert coach.wait_job(up.json()["job"]["id"])["status"] == "done"
        ref = {t["index"]: t for t in coach.ok("GET", "/throws", params={"session_id": up.json()["session"]["id"]})["items"]}
        assert sorted(ref) == [0, 1]

        live = wait_for(lambda: (lv := coach.ok("GET", f"/live/{sid}"))["stats"]["received_bytes"] ==
                        len(device.before) + len(DEVICE_MARKER) + len(device.after) and lv, 20,
                        "the server to store every byte")
        stored_live = {t["index"]: t for t in coach.ok("GET", "/throws", params={"session_id": sid})["items"]}
        cli.proc.send_signal(signal.SIGINT)
        code = cli.finish()
    finally:
        cli.kill()
        if device.is_alive():
            device.join(60)
        if link.exists():
            device.unplug_for_good()
    out, err = "\n".join(cli.out), "\n".join(cli.err)
    assert code == 0, err
    assert "Traceback" not in err

    # throws: printed as they came, stored live, and after the end's job — all as the upload of the same samples
    printed = _printed_throws(cli.out)
    assert sorted(printed) == sorted(stored_live) == [0, 1], out
    for i in ref:
        _assert_peaks_match(printed[i], ref[i], PEAKS[:3], f"printed throw {i}")
        assert printed[i]["quality"] == ref[i]["quality"]
        _assert_peaks_match(stored_live[i], ref[i], PEAKS, f"live throw {i}")
    m = re.search(rf"session {sid} ended; analysis job (\d+)", out)
    assert m, out
    assert f"dashboard {live_server.url}/#/sessions/{sid}" in out
    assert coach.wait_job(int(m.group(1)))["status"] == "done"
    final = {t["index"]: t for t in coach.ok("GET", "/throws", params={"session_id": sid})["items"]}
    assert sorted(final) == [0, 1]
    for i in ref:
        _assert_peaks_match(final[i], ref[i], PEAKS, f"analysed throw {i}")
        assert "(live)" not in final[i]["analysis_version"]

    # the raw stream: every byte the device wrote, once, in order; the server's markers where it went away
    stored = coach.get(f"/sessions/{sid}/files/live_stream.txt")
    assert stored.status_code == 200
    assert stored.content == bytes(device.before) + DEVICE_MARKER + bytes(device.after) + DEVICE_MARKER
    # the local copy (--save) is the same stream, and a bundle the offline analysis gives the same throws from
    assert (copy / "live_stream.txt").read_bytes() == stored.content
    assert f"keeping a local copy in {copy}/" in err
    offline = subprocess.run([sys.executable, "-m", "throwlab", "analyze", str(copy), "--quiet", "--json",
                              str(tmp_path / "offline.json")], capture_output=True, text=True, timeout=120, env=_env())
    assert offline.returncode == 0, offline.stderr
    doc = json.loads((tmp_path / "offline.json").read_text())
    assert len(doc["throws"]) == 2
    for th in doc["throws"]:
        got = th["kinetics"]["peaks"]["elbow_varus_torque_nm"]["value"]
        assert got == pytest.approx(final[th["index"]]["peak_elbow_varus_torque_nm"], rel=1e-6)

    # bad lines: counted by the server, reported by the command with examples; lost samples counted
    stats = live["stats"]
    counts = {r: sum(1 for i in spots if reasons[spots.index(i) % len(garbage)] == r) for r in set(reasons) - {None}}
    assert stats["malformed"] == {**counts, "truncated_by_disconnect": 1}
    for reason in counts:
        assert f"({reason}):" in err, reason
    lost = len(device.lost) // 2
    assert lost > 50 and stats["lost_samples"] == 2 * lost
    assert f"lost samples {2 * lost}" in err
    assert "device disconnected:" in err and "server connection lost" in err
    assert "\033[" not in err  # not a terminal: no status line


def test_status_line_on_a_terminal_then_no_end_and_resume(live_server, coach, tmp_path):
    """On a terminal the status line is drawn in place; --no-end leaves the session live; --resume goes on
    with it from where the server's stream ends (the second run's device break is marked); SIGTERM ends."""
    rec = simulate_session(SimulationSettings(fs_hz=FS_HZ, n_throws=0, seed=SEED)).recording
    lines = list(recording_to_lines(rec.upper_arm, rec.forearm))
    part1, part2 = b"".join(lines[:600]), b"".join(lines[600:1000])
    link = tmp_path / "ttyIMU"
    port = Pty(link)
    term, term_sub = pty.openpty()
    proc = subprocess.Popen([*CMD, "--serial", str(link), "--athlete", str(coach.athlete_id), "--server",
                             live_server.url, "--no-end"], stdout=subprocess.PIPE, stderr=term_sub, text=True,
                            env=_env(THROWLAB_TOKEN=coach.token), start_new_session=True)
    os.close(term_sub)
    screen = bytearray()

    def read_terminal() -> None:
        while True:
            try:
                data = os.read(term, 4096)
            except OSError:  # the child closed the terminal
                return
            if not data:
                return
            screen.extend(data)

    reader = threading.Thread(target=read_terminal, daemon=True)
    reader.start()
    try:
        wait_for(lambda: b"device connected:" in screen, 20, "the first run to open the device")
        sid = int(re.search(rb"live session (\d+) created", bytes(screen)).group(1))
        for i in range(0, len(part1), 4000):  # about a second of data, in pieces
            port.write(part1[i:i + 4000])
            time.sleep(0.1)
        wait_for(lambda: b"300 + 300 samples" in screen, 20, "the status line to count the samples")
        wait_for(lambda: coach.ok("GET", f"/live/{sid}")["stats"]["received_bytes"] == len(part1), 20,
                 "the server to store the first part")
        proc.send_signal(signal.SIGINT)
        out1, _ = proc.communicate(timeout=60)
        reader.join(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(term)
    assert proc.returncode == 0, bytes(screen).decode(errors="replace")
    status = bytes(screen).decode(errors="replace")
    assert "\r\033[K" in status and f"session {sid} · device connected" in status and "0 malformed" in status
    assert f"session {sid} stays live; resume it with --resume {sid}" in out1
    assert coach.ok("GET", f"/live/{sid}")["state"] == "idle"

    cli = Cli(["--serial", str(link), "--server", live_server.url, "--resume", str(sid), "--save",
               str(tmp_path / "copy")], _env(THROWLAB_TOKEN=coach.token))
    try:
        cli.wait_line(cli.err, "device connected:", 1)
        assert any(f"live session {sid} resumed" in line for line in cli.err)
        port.write(part2)
        expected = part1 + DEVICE_MARKER + DEVICE_MARKER + part2  # run 1 stopped, run 2 resumed: two breaks
        wait_for(lambda: coach.ok("GET", f"/live/{sid}")["stats"]["received_bytes"] == len(expected), 20,
                 "the server to store the second part")
        cli.proc.send_signal(signal.SIGTERM)  # as a service manager stops it: the same as Ctrl+C
        assert cli.finish() == 0, "\n".join(cli.err)
    finally:
        cli.kill()
        port.unplug()
    assert any(f"session {sid} ended; analysis job" in line for line in cli.out), cli.out
    stored = coach.get(f"/sessions/{sid}/files/live_stream.txt")
    assert stored.status_code == 200 and stored.content == expected + DEVICE_MARKER
    # a copy kept from the resume on: the server's stream from there, and the session's body and ball mass
    assert (tmp_path / "copy" / "live_stream.txt").read_bytes() == DEVICE_MARKER + part2 + DEVICE_MARKER
    doc = json.loads((tmp_path / "copy" / "session.json").read_text())
    assert doc["ball_mass_kg"] == 0.145 and doc["athlete"] == coach.ok("GET", f"/athletes/{coach.athlete_id}")["body"]


def test_the_server_lost_for_good_leaves_every_byte_in_the_local_copy(tmp_path):
    """The server dies and never comes back: Ctrl+C exits 1, says what the server lacks and where the whole
    stream is kept; the local copy holds every byte the device wrote (and the stop's marker)."""
    srv = ServerProcess(tmp_path / "server").start()
    try:
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "Lost"})
        ids = make_users(admin, team["id"], "lost")
        api = Api(srv, "lost-coach@test", PASSWORD)
        token = api.client.headers["Authorization"].split()[1]
        rec = simulate_session(SimulationSettings(fs_hz=FS_HZ, n_throws=0, seed=SEED)).recording
        lines = list(recording_to_lines(rec.upper_arm, rec.forearm))
        part1, part2 = b"".join(lines[:600]), b"".join(lines[600:1200])
        link, copy = tmp_path / "ttyIMU", tmp_path / "copy"
        port = Pty(link)
        cli = Cli(["--serial", str(link), "--athlete", str(ids["athlete"]), "--server", srv.url, "--save", str(copy)],
                  _env(THROWLAB_TOKEN=token))
        try:
            cli.wait_line(cli.err, "device connected:", 1)
            sid = int(re.search(r"live session (\d+) created", "\n".join(cli.err)).group(1))
            port.write(part1)
            wait_for(lambda: api.ok("GET", f"/live/{sid}")["stats"]["received_bytes"] == len(part1), 20,
                     "the server to store the first part")
            body = api.ok("GET", f"/athletes/{ids['athlete']}")["body"]
            srv.kill()
            port.write(part2)
            cli.wait_line(cli.err, "server connection lost", 1)
            wait_for(lambda: (copy / "live_stream.txt").stat().st_size == len(part1) + len(part2), 20,
                     "the command to read the second part")
            cli.proc.send_signal(signal.SIGINT)
            code = cli.finish(timeout=90)
        finally:
            cli.kill()
            port.unplug()
    finally:
        srv.stop()
    err = "\n".join(cli.err)
    assert code == 1, err
    assert "has not stored the last" in err and f"every byte is in the local copy {copy}/" in err
    assert f"throwlab analyze {copy}" in err and "Traceback" not in err
    assert (copy / "live_stream.txt").read_bytes() == part1 + part2 + DEVICE_MARKER
    assert json.loads((copy / "session.json").read_text()) == {"athlete": body, "ball_mass_kg": 0.145}


def test_a_failing_local_copy_loses_nothing_for_the_server(tmp_path, capsys):
    """The local copy's disk fills up mid-stream: the command says so once and streams on; bytes the copy
    holds are read back from it, later ones stay in memory — the server gets every byte."""
    import asyncio

    from throwlab.cli_stream import Console, LocalCopy, StreamSettings, Streamer

    streamer = Streamer(StreamSettings(port="/dev/null", server="http://127.0.0.1:1", token="t"), Console(False))
    streamer._wake = asyncio.Event()
    copy = streamer._copy = LocalCopy(tmp_path / "copy", {"ball_mass_kg": 0.0})
    streamer.outbox = Outbox(acked=0, read_back=copy.read, max_memory_bytes=10)
    streamer._on_batch(b"line 1\n", [], None)
    os.close(copy._fd)
    copy._fd = os.open(os.devnull, os.O_RDONLY)  # from now on every write fails (as on a full disk)
    streamer._on_batch(b"line 2\n", [], None)
    streamer._on_batch(b"line 3\n", [], None)
    assert b"".join(streamer.outbox.take(4096)) == b"line 1\nline 2\nline 3\n"
    assert (tmp_path / "copy" / "live_stream.txt").read_bytes() == b"line 1\n"
    err = capsys.readouterr().err
    assert err.count("the local copy in") == 1 and "streaming to the server goes on" in err
    copy.close()


def test_the_local_copy_carries_the_setups_sensor_calibrations(live_server, coach, tmp_path):
    """--save for a session of a sensor setup: calibration.json holds what the server applies (the newest
    calibration of each of the setup's sensors), so `throwlab analyze DIR` gives the server's numbers."""
    import asyncio
    from datetime import datetime, timezone

    import httpx

    from throwlab.cli import uncalibrated
    from throwlab.cli_stream import Console, StreamSettings, Streamer
    from throwlab.formats.bundle import load_bundle

    rec = simulate_session(SimulationSettings(fs_hz=FS_HZ, n_throws=0, seed=SEED)).recording
    cals = json.loads(uncalibrated(rec, 5)[1])
    team_id = coach.ok("GET", f"/athletes/{coach.athlete_id}")["team_id"]
    sensor = coach.ok("POST", "/sensors", 201, json={"team_id": team_id, "serial": "SN-copy-fa"})["id"]
    coach.ok("POST", f"/sensors/{sensor}/calibrations", 201, json=cals["upper_arm"])  # an older one
    coach.ok("POST", f"/sensors/{sensor}/calibrations", 201, json=cals["forearm"])
    setup = coach.ok("POST", "/setups", 201, json={"athlete_id": coach.athlete_id, "forearm_sensor_id": sensor,
                                                   "date": datetime.now(timezone.utc).date().isoformat()})
    live = coach.ok("POST", "/live", 201, json={"athlete_id": coach.athlete_id, "setup_id": setup["id"],
                                                "ball_mass_kg": 0.145})
    settings = StreamSettings(port="/dev/null", server=live_server.url, token=coach.token,
                              save_dir=str(tmp_path / "copy"))

    async def open_copy():
        async with httpx.AsyncClient(base_url=live_server.url + "/api/v1",
                                     headers={"Authorization": f"Bearer {coach.token}"}) as client:
            return await Streamer(settings, Console(False))._open_copy(client, live)

    copy = asyncio.run(open_copy())
    try:
        assert json.loads((tmp_path / "copy" / "calibration.json").read_text()) == {"forearm": cals["forearm"]}
        copy.append(b"".join(recording_to_lines(rec.upper_arm, rec.forearm)))
    finally:
        copy.close()
    bundle = load_bundle(tmp_path / "copy")
    assert bundle.calibrated == ("forearm",) and bundle.ball_mass_kg == 0.145
    assert copy.files == ["live_stream.txt", "session.json", "calibration.json"]
    coach.ok("POST", f"/live/{live['session']['id']}/end", 202)
