"""SerialSource on a real pseudo-terminal: a simulated device writes the protocol at its real rate.

The device is the master side of ``pty.openpty()``; SerialSource opens the slave through a symlink (the
"device path"), as pyserial opens any serial device. Unplugging closes the pty and removes the symlink (the
path disappears); replugging makes a new pty and points the symlink at it.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from tests.live.bad_lines import BAD_LINES
from tests.live.pty_device import Pty
from throwlab.live import ParsedBatch, SerialSource, recording_to_lines
from throwlab.live.protocol import TRUNCATED_BY_DISCONNECT
from throwlab.motion.recording import ArmRecording
from throwlab.motion.simulate import SimulationSettings, simulate_session

FS_HZ = 500.0


@pytest.fixture(scope="module")
def recording() -> ArmRecording:
    """The simulator's 500 Hz session without throws (≈18 s, with magnetometer); tests take slices."""
    return simulate_session(SimulationSettings(fs_hz=FS_HZ, n_throws=0, seed=1)).recording


def arm_slice(rec: ArmRecording, seconds: float) -> ArmRecording:
    n = int(seconds * FS_HZ)
    return ArmRecording(rec.upper_arm.slice(0, n), rec.forearm.slice(0, n))


# ------------------------------------------------------------------------------------------- the device


@dataclass
class Receiver:
    """What SerialSource delivered, collected from its thread."""

    batches: list[ParsedBatch] = field(default_factory=list)
    statuses: list[str] = field(default_factory=list)
    connected: threading.Semaphore = field(default_factory=lambda: threading.Semaphore(0))
    disconnected: threading.Semaphore = field(default_factory=lambda: threading.Semaphore(0))
    cpu_s: float = 0.0

    def on_batch(self, batch: ParsedBatch) -> None:
        self.batches.append(batch)

    def on_status(self, status: str) -> None:
        self.statuses.append(status)
        if status == "connected":
            self.connected.release()
        elif status.startswith("disconnected"):
            self.disconnected.release()

    def n_samples(self) -> int:
        return sum(b.n_samples for b in self.batches)

    def wait_samples(self, n: int, timeout_s: float = 5.0) -> None:
        deadline = time.monotonic() + timeout_s
        while self.n_samples() < n and time.monotonic() < deadline:
            time.sleep(0.01)
        assert self.n_samples() == n, f"received {self.n_samples()} samples, expected {n}"

    def samples(self, sensor: str) -> dict[str, np.ndarray]:
        parts = [b.sensor(sensor) for b in self.batches]
        return {k: np.concatenate([getattr(p, k) for p in parts]) for k in ("seq", "t_s", "gyr_rps", "acc_mps2")}

    def raw(self) -> bytes:
        return b"".join(b.raw for b in self.batches)


def start_source(link: Path, rx: Receiver) -> tuple[SerialSource, threading.Event, threading.Thread]:
    source = SerialSource(str(link), reconnect_s=0.2, read_timeout_s=0.05)
    stop = threading.Event()

    def target() -> None:
        t0 = time.thread_time()
        try:
            source.run(rx.on_batch, stop, rx.on_status)
        finally:
            rx.cpu_s = time.thread_time() - t0

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return source, stop, thread


def stop_source(stop: threading.Event, thread: threading.Thread) -> None:
    stop.set()
    thread.join(timeout=2.0)
    assert not thread.is_alive(), "SerialSource.run did not return after stop"


class Device:
    """Writes the lines of a recording at their real rate (sample time = time since the device started).

    Lines whose time comes while the device is unplugged are never written (lost).
    """

    def __init__(self, rec: ArmRecording) -> None:
        self.lines = list(recording_to_lines(rec.upper_arm, rec.forearm))
        self.t_s = np.concatenate([rec.upper_arm.t_s, rec.forearm.t_s])
        self.t_s.sort(kind="stable")  # the lines' order: both sensors share one clock, upper arm first
        self.next = 0
        self.t0 = time.monotonic()
        self.written: list[int] = []  # indices of the complete lines written

    def due(self) -> int:
        """Index one past the last line whose time has come."""
        return int(np.searchsorted(self.t_s, time.monotonic() - self.t0, side="right"))

    def stream(self, port: Pty, until_s: float, inject: dict[int, bytes] | None = None) -> bytes:
        """Write due lines every 5 ms until device time ``until_s``; ``inject[i]`` goes before line i."""
        out = bytearray()
        end = int(np.searchsorted(self.t_s, until_s, side="right"))
        while self.next < end:
            upto = min(self.due(), end)
            chunk = bytearray()
            for i in range(self.next, upto):
                if inject and i in inject:
                    chunk += inject[i]
                chunk += self.lines[i]
                self.written.append(i)
            if chunk:
                port.write(bytes(chunk))
                out += chunk
            self.next = upto
            time.sleep(0.005)
        return bytes(out)

    def reboot(self) -> None:
        """The device restarts: its clock and counters begin again (from the first line)."""
        self.next = 0
        self.t0 = time.monotonic()

    def skip_to_now(self) -> list[int]:
        """Lines whose time passed while unplugged: never written."""
        upto = self.due()
        skipped = list(range(self.next, upto))
        self.next = max(self.next, upto)
        return skipped


def expected(lines: list[int], sensor: str) -> np.ndarray:
    """Sample indices of ``sensor`` among the written line indices (lines alternate upper, fore)."""
    code = 0 if sensor == "upper_arm" else 1
    return np.array([i // 2 for i in lines if i % 2 == code], dtype=np.int64)


def assert_samples(rx: Receiver, rec: ArmRecording, idx_by_sensor: dict[str, np.ndarray]) -> None:
    """Every expected sample arrived exactly once, in order, with its values (within the printed precision)."""
    for sensor, idx in idx_by_sensor.items():
        got = rx.samples(sensor)
        truth = getattr(rec, sensor)
        np.testing.assert_array_equal(got["seq"], idx)  # seq = sample index here (no wrap in a few s)
        np.testing.assert_allclose(got["t_s"], truth.t_s[idx], rtol=0, atol=1e-9)
        # %.7g in deg/s and g: relative 5e-7 of the value, plus the quantisation of values near zero
        np.testing.assert_allclose(got["gyr_rps"], truth.gyr_rps[idx], rtol=6e-7, atol=1e-12)
        np.testing.assert_allclose(got["acc_mps2"], truth.acc_mps2[idx], rtol=6e-7, atol=1e-12)


# ------------------------------------------------------------------------------------------------ tests


def test_pty_stream_arrives_exactly_once_in_order(tmp_path, recording):
    """2 s of both sensors at 500 Hz (2000 lines at 1000 lines/s) through a real pty."""
    rec = arm_slice(recording, 2.0)
    link = tmp_path / "ttyIMU"
    port = Pty(link)
    rx = Receiver()
    source, stop, thread = start_source(link, rx)
    try:
        assert rx.connected.acquire(timeout=3.0)
        device = Device(rec)
        sent = device.stream(port, until_s=10.0)
        rx.wait_samples(len(device.lines))
    finally:
        stop_source(stop, thread)
        port.unplug()
    assert device.written == list(range(len(device.lines)))
    n = rec.upper_arm.n_samples
    assert_samples(rx, rec, {"upper_arm": np.arange(n), "forearm": np.arange(n)})
    assert rx.raw() == sent  # the raw bytes, verbatim
    stats = source.stats
    assert stats.n_malformed == 0 and stats.lines == 2 * n
    assert stats.lost_samples == {"upper_arm": 0, "forearm": 0}
    assert rx.statuses == ["connected", "disconnected: stopped"]
    assert len(rx.batches) > 20  # it streamed, rather than arriving in one piece at the end


@pytest.mark.parametrize("reboot", [False, True], ids=["device-goes-on", "device-restarts"])
def test_unplug_and_replug(tmp_path, recording, reboot):
    """Unplug mid-stream with half a line sent, leave the path missing, replug a new pty at the same path.

    The device either went on counting while unplugged (its samples of that time are lost) or restarted
    (clock and counter from 0 again)."""
    rec = arm_slice(recording, 2.5)
    link = tmp_path / "ttyIMU"
    port = Pty(link)
    rx = Receiver()
    source, stop, thread = start_source(link, rx)
    skipped: list[int] = []
    try:
        assert rx.connected.acquire(timeout=3.0)
        device = Device(rec)
        sent = device.stream(port, until_s=0.8)
        rx.wait_samples(len(device.written))  # all that was written is read before the cable goes
        half = device.lines[device.next][:25]  # the next line, cut off
        skipped.append(device.next)
        device.next += 1
        port.write(half)
        sent += half
        deadline = time.monotonic() + 3.0
        while source.parser.pending_bytes != len(half) and time.monotonic() < deadline:
            time.sleep(0.005)
        assert source.parser.pending_bytes == len(half)
        port.unplug()
        assert rx.disconnected.acquire(timeout=3.0)
        time.sleep(0.5)  # the path stays missing over a few reconnect attempts
        assert not link.exists()
        port = Pty(link)
        assert rx.connected.acquire(timeout=3.0)
        if reboot:
            device.reboot()
            sent += device.stream(port, until_s=1.0)
        else:
            skipped += device.skip_to_now()
            sent += device.stream(port, until_s=10.0)
        rx.wait_samples(len(device.written))
    finally:
        stop_source(stop, thread)
        port.unplug()

    if not reboot:
        assert len(skipped) > 100  # ≥ 0.5 s of samples were lost while unplugged
        assert sorted(device.written + skipped) == list(range(len(device.lines)))
    assert_samples(rx, rec, {s: expected(device.written, s) for s in ("upper_arm", "forearm")})
    stats = source.stats
    assert stats.malformed[TRUNCATED_BY_DISCONNECT] == 1
    assert stats.examples[TRUNCATED_BY_DISCONNECT][0].excerpt == half.decode()
    assert stats.n_malformed == 1
    for code, sensor in enumerate(("upper_arm", "forearm")):
        if reboot:  # a new clock: nothing is taken as lost
            assert stats.clock_restarts[sensor] == 1 and stats.lost_samples[sensor] == 0
        else:  # the samples produced while unplugged show up as sequence gaps (the cut line is one of them)
            assert stats.clock_restarts[sensor] == 0
            assert stats.lost_samples[sensor] == sum(1 for i in skipped if i % 2 == code)
    assert rx.raw() == sent
    assert rx.statuses[0] == "connected"
    assert rx.statuses[1].startswith("disconnected: ") and rx.statuses[1] != "disconnected: stopped"
    assert rx.statuses[2:] == ["reconnecting", "connected", "disconnected: stopped"]


def test_garbage_in_the_stream_is_reported_and_good_samples_arrive(tmp_path, recording):
    rec = arm_slice(recording, 1.0)
    garbage = {reason: line for reason, line in BAD_LINES.items() if reason != "too_long"}
    comments = b"# firmware 1.2.3, gyro 2000 dps\n"
    line_noise = b"\r\n"
    rx = Receiver()
    link = tmp_path / "ttyIMU"
    port = Pty(link)
    source, stop, thread = start_source(link, rx)
    try:
        assert rx.connected.acquire(timeout=3.0)
        port.write(b"# hello\n")  # alone: a batch without samples is delivered too (its raw bytes count)
        deadline = time.monotonic() + 3.0
        while not rx.batches and time.monotonic() < deadline:
            time.sleep(0.005)
        assert [(b.raw, b.n_samples, b.n_lines) for b in rx.batches] == [(b"# hello\n", 0, 1)]
        device = Device(rec)
        every = 37
        inject = {}
        kinds = list(garbage.values()) + [comments, line_noise]
        for k, i in enumerate(range(5, len(device.lines), every)):
            inject[i] = kinds[k % len(kinds)]
        sent = b"# hello\n" + device.stream(port, until_s=10.0, inject=inject)
        rx.wait_samples(len(device.lines))
    finally:
        stop_source(stop, thread)
        port.unplug()
    n = rec.upper_arm.n_samples
    assert_samples(rx, rec, {"upper_arm": np.arange(n), "forearm": np.arange(n)})
    stats = source.stats
    injected = list(inject.values())
    counts = {reason: injected.count(line) for reason, line in garbage.items()}
    counts["field_count"] += counts.pop("binary")  # 2 fields
    assert all(c >= 2 for c in counts.values())
    for reason, c in counts.items():
        assert stats.malformed[reason] == c, reason
        assert len(stats.examples[reason]) == min(c, 5)
    assert stats.comments == injected.count(comments) + 1
    assert stats.blank == injected.count(line_noise)
    assert stats.lines == 2 * n + len(injected) + 1
    assert stats.lost_samples == {"upper_arm": 0, "forearm": 0}
    # every rejected line is named with its line number and an excerpt of what it was
    lines = sent.split(b"\n")
    for b in rx.batches:
        for m in b.malformed:
            assert m.excerpt == repr(lines[m.line_no - 1][:48])[2:-1]
    assert rx.raw() == sent


def test_missing_port_retries_quietly_and_idle_port_does_not_spin(tmp_path):
    """No device at first (retries every reconnect_s), then an idle device: little CPU, stop is prompt."""
    link = tmp_path / "ttyIMU"
    rx = Receiver()
    _source, stop, thread = start_source(link, rx)
    time.sleep(0.6)  # three failed attempts
    assert rx.statuses[0].startswith("disconnected: ") and "No such file" in rx.statuses[0]
    assert rx.statuses[1:] == ["reconnecting"]  # reported once per outage, not per attempt
    port = Pty(link)
    try:
        assert rx.connected.acquire(timeout=3.0)
        time.sleep(1.0)  # connected, nothing sent
        t_stop = time.monotonic()
        stop_source(stop, thread)
        assert time.monotonic() - t_stop < 0.5
    finally:
        port.unplug()
    assert rx.statuses[-2:] == ["connected", "disconnected: stopped"]
    assert rx.batches == []
    assert rx.cpu_s < 0.25, f"the reader thread used {rx.cpu_s:.2f} s of CPU in ~1.6 s"


def test_device_path_disappearing_counts_as_unplugged(tmp_path):
    """udev removes the /dev/serial/by-id link on unplug: the path going is enough, even if reads don't fail."""
    link = tmp_path / "ttyIMU"
    port = Pty(link)
    rx = Receiver()
    _source, stop, thread = start_source(link, rx)
    try:
        assert rx.connected.acquire(timeout=3.0)
        os.unlink(link)  # the pty itself stays open and readable
        assert rx.disconnected.acquire(timeout=3.0)
        os.symlink(os.ttyname(port.slave), link)
        assert rx.connected.acquire(timeout=3.0)
    finally:
        stop_source(stop, thread)
        os.close(port.master)
        os.close(port.slave)
    assert rx.statuses == ["connected", f"disconnected: the device path {link} has disappeared", "reconnecting",
                           "connected", "disconnected: stopped"]


def test_bytes_read_just_before_the_device_goes_are_delivered():
    """The read gathers a few ms of data; a device unplugged in that pause must not take the bytes already read
    with it (they reach the parser; the next read reports the disconnect)."""
    import serial

    class Port:  # a port whose device disappears after the first read
        def __init__(self) -> None:
            self.reads = 0

        @property
        def in_waiting(self) -> int:
            if self.reads:
                raise serial.SerialException("device reports readiness to read but returned no data")
            return 5

        def read(self, n: int) -> bytes:
            self.reads += 1
            return b"UA,1,"[:n]

    assert SerialSource._read_available(Port()) == b"UA,1,"
