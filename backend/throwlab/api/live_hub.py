"""The live hub: every live session being recorded on this server (``docs/live_api.md``).

One :class:`LiveRun` per live session that a source has attached to since the server started:

- **a worker thread** owns the session's raw stream file, :class:`~throwlab.live.protocol.LineParser` and
  :class:`~throwlab.live.session.LiveAnalyzer`. It takes *everything* queued at once (so batches grow when it
  falls behind: 2 kHz × 2 sensors costs a few numpy calls per batch, not per line), appends the bytes to the
  file verbatim, ``fsync`` s, and only then parses them and feeds the analyzer. Each throw the analyzer
  completes is stored at once through the single writer (its row, contract JSON and the team's flag rules)
  and published. The event loop never parses, analyses or touches the file;
- **sources** put bytes into the run's inbox (bounded: a producer waits when the worker is behind, which
  pushes back on the websocket's TCP stream or the serial thread): the websocket route, or a
  :class:`~throwlab.live.serial_source.SerialSource` thread the hub runs for a port of this machine
  (``run_raw``: what the port delivers — a partial line too — is stored before anything parses it, and the
  run's parser is the stream's only one). One source at a time;
- **events** go to subscribers (:meth:`LiveHub.subscribe`, async iterators on the event loop): ``throw``,
  ``pose`` (≤ 30/s while the arm moves), ``status`` (the :meth:`LiveHub.snapshot`, on change, ≤ 2/s) and
  ``ended``. A subscriber that does not keep up keeps only the newest pose and status; throws and ``ended``
  are never dropped.

Device breaks. When a device goes away (a websocket client's ``{"type": "device", "state": "disconnected"}``,
the server's serial port unplugged or stopped, a serial source attaching after other bytes), the parser is
flushed — a half-received line is dropped as ``truncated_by_disconnect`` and a restarted device clock is
recognised — and :data:`DEVICE_MARKER` is appended to the file and parsed like any bytes. Whoever re-reads the
file (a restarted server here, :func:`~throwlab.live.protocol.stream_batches`; the bundle reader for the
analysis job) flushes before
each marker and so sees exactly what the live parser saw.

Resuming. After a restart a session still ``live`` keeps its file. The first source to attach (or an end)
loads it: the file is re-parsed and fed to a fresh analyzer (in chunks, so the analyzer goes through the
same states), throws whose index is already stored are not stored again, and the stream continues where the
file ends (the websocket's ``hello`` says how many bytes are stored). A server-side serial source running
when the server stopped is remembered in the database and started again by :meth:`LiveHub.start`.

Here, not in :mod:`throwlab.live` (which has no server parts): the hub stores through :mod:`throwlab.services`
and publishes the API's own shapes (:mod:`throwlab.api.schemas`).

Ending (:meth:`LiveHub.end`): the source is stopped, the worker writes what is queued and closes the file,
the file goes into the raw store as ``live_stream.txt`` (verbatim) beside a ``session.json`` holding the body
parameters and ball mass the live analysis used (and a ``calibration.json`` with the setup's sensor
calibrations it applied, if any), and one transaction adds the session's files, its digest,
the final stats and its analysis job — which moves the status from ``live`` to ``queued``; the job's results
replace the live throws. At server shutdown every run writes what it has, fsyncs and closes its file; the
sessions stay ``live`` and resume later.
"""

from __future__ import annotations

import asyncio
import collections
import concurrent.futures
import json
import logging
import os
import signal
import threading
import time
import weakref
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, AsyncIterator, Callable

import numpy as np
import orjson

from throwlab.api.schemas import SessionPublic, ThrowPublic
from throwlab.formats.bundle import athlete_from_json
from throwlab.formats.calibration_json import parse_bundle_calibration
from throwlab.formats.results_json import throw_to_dict
from throwlab.jobs.metrics import throw_metrics
from throwlab.jobs.worker import ANALYSIS_VERSION, RESULT_ZLIB_LEVEL, ThrowRow, bundle_digest
from throwlab.live.protocol import DEVICE_MARKER, LineParser, ParsedBatch, ParseStats, stream_batches
from throwlab.live.serial_source import CONNECTED, DISCONNECTED, RECONNECTING, SerialSource
from throwlab.live.session import LiveAnalyzer, LiveSettings
from throwlab.motion.pipeline import AnalysisSettings, PriorAlignment
from throwlab.services import live as live_svc
from throwlab.services.errors import Conflict, Invalid, ServiceError, Unavailable

log = logging.getLogger("throwlab.live")

#: Appended to the raw stream (and parsed) where a device went away; readers flush their parser before it.
#: The analysis version stored with throws found live (the end-of-session job's results replace them).
LIVE_VERSION_SUFFIX = " (live)"
IMUS = ("upper_arm", "forearm")
#: Event types a slow subscriber may miss (only the newest of each is kept).
COALESCED = ("pose", "status")

def _json_bytes(obj: dict) -> bytes:
    """A throw's contract JSON (~1 MB at 1 kHz) from ``throw_to_dict(arrays=True)``: orjson writes the numpy
    series directly, the same text as json of the lists, several times sooner — which matters for the
    ≤ 100 ms from a throw's end to it being visible."""
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)


WEBSOCKET = "websocket"
SERIAL = "serial"


@dataclass(frozen=True)
class HubSettings:
    """max_pending_bytes: received bytes a run holds before they are written (producers wait beyond it);
    replay_chunk_bytes: a stored stream is re-fed to the analyzer in pieces of this size on resume;
    pose_interval_s / status_interval_s: least time between pose / status events of a session;
    stats_save_s: how often the running stats are saved while streaming; serial_reconnect_s,
    serial_read_timeout_s: the server-side serial source's (see :class:`SerialSource`); serial_ports: the
    device path patterns a server-side source may open (THROWLAB_LIVE_SERIAL_PORTS), checked again when a
    remembered source is restarted at start-up — None: remembered sources are left alone (not restarted,
    not forgotten)."""

    max_pending_bytes: int = 8 << 20
    replay_chunk_bytes: int = 256 << 10
    pose_interval_s: float = 1.0 / 30.0
    status_interval_s: float = 0.5
    stats_save_s: float = 5.0
    serial_reconnect_s: float = 0.5
    serial_read_timeout_s: float = 0.1
    serial_ports: tuple[str, ...] | None = None


class StreamClosed(ServiceError):
    """The run takes no more bytes: the session is ending or ended (410), or storing failed (503)."""

    status_code = 410


# ------------------------------------------------------------------------------------------ pure helpers


def serial_device(port: str) -> str:
    """The device a port path names, symlinks resolved (/dev/serial/by-id/… and /dev/ttyUSB0 may be one
    device); the path itself when it does not exist (yet)."""
    return os.path.realpath(port)


def stats_dict(st: ParseStats | None, received_bytes: int, t_last_s: float | None) -> dict:
    """The contract's ``Stats`` object (docs/live_api.md) of a stream's running counts."""
    if st is None:
        st = LineParser().stats
    examples = sorted((e for ex in st.examples.values() for e in ex), key=lambda e: e.line_no)
    return {"received_bytes": int(received_bytes), "lines": st.lines, "lines_ok": st.lines_ok,
            "comments": st.comments, "blank": st.blank,
            "malformed": {r: n for r, n in st.malformed.items() if n},
            "examples": [{"line_no": e.line_no, "reason": e.reason, "message": e.message, "excerpt": e.excerpt}
                         for e in examples],
            "lost_samples": int(sum(st.lost_samples.values())), "seq_resets": int(sum(st.seq_resets.values())),
            "clock_restarts": int(sum(st.clock_restarts.values())), "samples": dict(st.samples),
            "t_last_s": None if t_last_s is None else round(float(t_last_s), 6)}


def prior_of(alignment: dict | None):
    """A sensor setup's stored alignment (the contract's ``alignment`` object) as a ``PriorAlignment``."""
    if not alignment or not all((alignment.get(k) or {}).get("R_seg_imu") for k in IMUS):
        return None
    mag = {k: alignment[k].get("magnetic_reference_g_ut") for k in IMUS}
    return PriorAlignment({k: np.asarray(alignment[k]["R_seg_imu"], dtype=float) for k in IMUS},
                          {k: None if v is None else np.asarray(v, dtype=float) for k, v in mag.items()})


# ------------------------------------------------------------------------------------------------ inbox


class _Inbox:
    """The run's work queue: a FIFO of items, bounded in bytes; thread-safe."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._items: collections.deque = collections.deque()
        self._bytes = 0
        self._cond = threading.Condition()
        self._closed: StreamClosed | None = None

    def put(self, item: tuple, size: int = 0, block: bool = True) -> bool:
        """Queue ``item``; with ``block`` wait while the inbox is full. False if full and not blocking.
        Raises the close reason once closed."""
        with self._cond:
            while True:
                if self._closed is not None:
                    raise self._closed
                if not self._bytes or self._bytes + size <= self.max_bytes or not size:
                    break
                if not block:
                    return False
                self._cond.wait(1.0)
            self._items.append(item)
            self._bytes += size
            self._cond.notify_all()
            return True

    def put_last(self, item: tuple, reason: StreamClosed) -> None:
        """Queue a final item and close: later puts raise ``reason`` (waiting producers wake up)."""
        with self._cond:
            self._items.append(item)
            if self._closed is None:
                self._closed = reason
            self._cond.notify_all()

    def close(self, reason: StreamClosed) -> None:
        with self._cond:
            if self._closed is None:
                self._closed = reason
            self._cond.notify_all()

    def take_all(self) -> list[tuple]:
        with self._cond:
            while not self._items:
                self._cond.wait()
            items = list(self._items)
            self._items.clear()
            self._bytes = 0
            self._cond.notify_all()
            return items


# ------------------------------------------------------------------------------------------ subscribers


class Subscription:
    """An async iterator of one session's events (see the module docstring); ends after ``ended``, when
    closed, or when the hub stops. Use ``with hub.subscribe(sid) as sub: async for ev in sub: ...`` (or call
    :meth:`close`); the hub holds it weakly, so one its consumer dropped also unsubscribes."""

    def __init__(self, hub: "LiveHub", session_id: int) -> None:
        self.hub, self.session_id = hub, session_id
        self._q: collections.deque[dict] = collections.deque()
        self._wake = asyncio.Event()
        self._closed = False
        self.dropped = 0

    def _push(self, ev: dict) -> None:  # on the event loop
        if self._closed:
            return
        kind = ev.get("type")
        if kind in COALESCED:
            for old in self._q:
                if old.get("type") == kind:
                    self._q.remove(old)
                    self.dropped += 1
                    break
        self._q.append(ev)
        self._wake.set()

    def _finish(self) -> None:
        self._closed = True
        self._wake.set()

    def close(self) -> None:
        self._finish()
        self.hub._unsubscribe(self)

    async def aclose(self) -> None:
        self.close()

    def __enter__(self) -> "Subscription":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __aiter__(self) -> "Subscription":
        return self

    async def __anext__(self) -> dict:
        while not self._q:
            if self._closed:
                raise StopAsyncIteration
            self._wake.clear()
            await self._wake.wait()
        ev = self._q.popleft()
        if ev.get("type") == "ended":
            self.close()
        return ev

    async def next(self, timeout: float) -> dict | None:
        """The next event, or None after ``timeout`` seconds without one; StopAsyncIteration at the end."""
        try:
            return await asyncio.wait_for(self.__anext__(), timeout)
        except asyncio.TimeoutError:
            return None


# -------------------------------------------------------------------------------------------------- run


class LiveRun:
    """One live session's stream in this server (see the module docstring). Created by the hub.

    Attributes read by the routes (from any thread; each is replaced whole by the worker):
        received_bytes: bytes of the raw stream file durably stored (fsynced), markers included.
        stats: the parser's running counts (None before any byte); t_last_s: newest sample time, s.
        source: None, ``"websocket"`` or ``"serial:<port>"``; device: None or the device's state
        (``connected`` / ``disconnected`` / ``reconnecting``); device_detail: why it disconnected.
    """

    def __init__(self, hub: "LiveHub", inputs: Any, path: Path, data: bytes, analyze: bool = True) -> None:
        """analyze: False for a run loaded only to be ended — the stored stream is parsed (for the final
        counts) but not analysed: the end's job analyses all of it anyway."""
        self.hub, self.inputs, self.path = hub, inputs, path
        self.analyze = analyze
        self.session_id: int = inputs.session_id
        self.settings = hub.settings
        athlete, _ = athlete_from_json(inputs.athlete_json, file="athlete record")
        self.athlete_json = inputs.athlete_json
        #: the setup's sensor calibrations as a bundle's calibration.json (applied live; kept for the job)
        self.calibration_json: bytes | None = None
        calibration = None
        if inputs.calibration:
            self.calibration_json = json.dumps(inputs.calibration, indent=1).encode() + b"\n"
            calibration = parse_bundle_calibration(self.calibration_json, file="the setup's sensor calibrations")
        self.analyzer = LiveAnalyzer(athlete, LiveSettings(analysis=AnalysisSettings(ball_mass_kg=inputs.ball_mass_kg)),
                                     prior=prior_of(inputs.setup_alignment), calibration=calibration)
        self.parser = LineParser()
        self.stored_idx: set[int] = set(inputs.stored_idx)
        self.n_throws = len(self.stored_idx)
        self.received_bytes = len(data)
        at = data.rfind(DEVICE_MARKER)
        self._since_break = len(data) if at < 0 else len(data) - at - len(DEVICE_MARKER)
        self.stats: ParseStats | None = None
        self.t_last_s: float | None = None
        self.session_row: dict | None = None
        self.source: str | None = None
        self.source_kind: str | None = None
        self.device: str | None = None
        self.device_detail: str | None = None
        self.storage_error: str | None = None
        self.analysis_error: str | None = None
        self.replaying = True
        self.ending = False
        self.finished = False
        self._serial: tuple[SerialSource, threading.Event, threading.Thread] | None = None
        self.serial_port: str | None = None  # the port of the running server-side serial source
        self.serial_device: str | None = None  # the device it is (symlinks resolved: one session per device)
        self._lock = threading.Lock()
        self._stopping = False
        self._last_pose = 0.0
        self._pose_moving = False
        self._last_save = time.monotonic()
        self._saved_stats: str | None = None
        self.inbox = _Inbox(self.settings.max_pending_bytes)
        self._fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
        #: (throw index, s in the analyzer feed that found it, s from then until it was committed), newest last
        self.timings: collections.deque[tuple[int, float, float]] = collections.deque(maxlen=100)
        self._replay_data: bytes | None = data  # handed to the worker, then dropped (not kept by the thread)
        self._thread = threading.Thread(target=self._work, daemon=True, name=f"throwlab-live-{self.session_id}")

    def start(self) -> None:
        self._thread.start()

    # ----------------------------------------------------------------------------------- sources (API)

    @property
    def state(self) -> str:
        if self.finished and self.ending:
            return "ended"
        if self.source is not None:
            return "streaming"
        return "idle" if self.received_bytes else "waiting"

    def attach(self, kind: str, label: str) -> None:
        """Make ``label`` the run's source (Conflict if another is attached)."""
        with self._lock:
            if self.ending:
                raise StreamClosed(f"live session {self.session_id} is ending")
            if self.storage_error:
                raise Unavailable(self.storage_error)
            if self.source is not None:
                raise Conflict(f"live session {self.session_id} already has a source attached ({self.source}); "
                               f"one source at a time", source=self.source)
            self.source, self.source_kind = label, kind
            self.device = None
            self.device_detail = None
        if kind == SERIAL:  # a new device connection: what came before is a finished stream
            self.inbox.put(("break", "a serial source attached", False))

    def detach(self, label: str) -> None:
        with self._lock:
            if self.source == label:
                self.source, self.source_kind = None, None
                self.device = None

    def put(self, data: bytes, block: bool = True) -> bool:
        """Queue received bytes (any thread; waits while the inbox is full unless not ``block``)."""
        if not data:
            return True
        return self.inbox.put(("data", bytes(data)), len(data), block)

    async def put_async(self, data: bytes) -> None:
        """:meth:`put` from the event loop: waits in a thread only when the inbox is full."""
        if not self.put(data, block=False):
            await asyncio.to_thread(self.put, data, True)

    def device_message(self, state: str, detail: str | None) -> None:
        """A forwarding client's device came or went; "disconnected" always appends :data:`DEVICE_MARKER`
        (the client counts it in the stream's offsets)."""
        if state not in (CONNECTED, DISCONNECTED):
            raise Invalid(f"device state must be \"{CONNECTED}\" or \"{DISCONNECTED}\", not {json.dumps(state)}",
                          field="state")
        self.device, self.device_detail = state, (detail or None) if state == DISCONNECTED else None
        if state == DISCONNECTED:
            self.inbox.put(("break", detail or "the device disconnected", True))

    def call(self, fn: Callable[[], Any]) -> concurrent.futures.Future:
        """Run ``fn`` in the worker after everything queued so far; a future of its result."""
        fut: concurrent.futures.Future = concurrent.futures.Future()
        self.inbox.put(("call", fn, fut))
        return fut

    # ------------------------------------------------------------------------------------ serial source

    def start_serial(self, port: str, baudrate: int) -> None:
        label = f"serial:{port}"
        self.attach(SERIAL, label)
        source = SerialSource(port, baudrate, reconnect_s=self.settings.serial_reconnect_s,
                              read_timeout_s=self.settings.serial_read_timeout_s)
        stop = threading.Event()

        def on_bytes(data: bytes) -> None:  # as read (bytes on disk before they are parsed)
            self.put(data)

        def on_status(status: str) -> None:
            if status == CONNECTED:
                self.device, self.device_detail = CONNECTED, None
            elif status == RECONNECTING:
                self.device = RECONNECTING
            elif status.startswith(DISCONNECTED):
                self.device = DISCONNECTED
                self.device_detail = status.partition(": ")[2] or None
                self.inbox.put(("break", status, False))

        def target() -> None:
            try:
                source.run_raw(on_bytes, stop, on_status)
            except StreamClosed:
                pass
            except Exception as exc:  # bad port settings, or storing failed
                log.warning("live session %s: serial source %s stopped: %s", self.session_id, port, exc)
                self.device, self.device_detail = DISCONNECTED, f"{type(exc).__name__}: {exc}"
                try:
                    self.inbox.put(("break", "the serial source failed", False))
                except StreamClosed:
                    pass
                try:  # it would fail again: a restarted server does not start it
                    self.hub._remember_serial(self.session_id, None, None)
                except Exception:
                    log.exception("live session %s: forgetting its failed serial source failed", self.session_id)
            finally:
                self.detach(label)
                if self._serial is not None and self._serial[2] is threading.current_thread():
                    self._serial, self.serial_port, self.serial_device = None, None, None

        thread = threading.Thread(target=target, daemon=True, name=f"throwlab-serial-{self.session_id}")
        self._serial = (source, stop, thread)
        self.serial_port, self.serial_device = port, serial_device(port)
        thread.start()

    def stop_serial(self, timeout_s: float = 5.0) -> bool:
        """Stop the server-side serial source if one runs (blocks until its thread ends); whether one ran."""
        serial = self._serial
        if serial is None:
            return False
        _source, stop, thread = serial
        stop.set()
        thread.join(timeout_s)
        if thread.is_alive():  # still holds the port (e.g. waiting to queue bytes it read): it stays "in use"
            log.error("live session %s: the serial thread did not stop within %.0f s; it ends when its last "
                      "bytes are queued", self.session_id, timeout_s)
        elif self._serial is serial:
            self._serial, self.serial_port, self.serial_device = None, None, None
        return True

    # ------------------------------------------------------------------------------------------ worker

    def _work(self) -> None:
        data, self._replay_data = self._replay_data or b"", None
        try:
            self._replay(data)
        except Exception as exc:
            log.exception("live session %s: resuming the stored stream failed", self.session_id)
            self.analysis_error = f"resuming the stored stream failed: {type(exc).__name__}: {exc}"
        finally:
            self.replaying = False
            del data
        while True:
            items = self.inbox.take_all()
            parts: list[bytes] = []
            for item in items:
                kind = item[0]
                if kind == "data":
                    parts.append(item[1])
                    continue
                self._ingest(parts)
                parts = []
                if kind == "break":
                    self._break(item[1], force=item[2])
                elif kind == "call":
                    fn, fut = item[1], item[2]
                    try:
                        fut.set_result(fn())
                    except BaseException as exc:  # noqa: BLE001 - handed to the caller
                        fut.set_exception(exc)
                elif kind == "stop":
                    self._close_file()
                    return
            self._ingest(parts)

    def _replay(self, data: bytes) -> None:
        if not data:
            return
        t0 = time.monotonic()
        for batch in stream_batches(self.parser, data, self.settings.replay_chunk_bytes):
            self._process(batch)
        log.info("live session %s: resumed %d stored bytes in %.1f s (%d throws known)", self.session_id,
                 len(data), time.monotonic() - t0, len(self.stored_idx))

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self._fd, view):]
        os.fsync(self._fd)

    def _ingest(self, parts: list[bytes]) -> None:
        if not parts or self.storage_error:
            return
        data = parts[0] if len(parts) == 1 else b"".join(parts)
        try:
            self._write(data)
        except OSError as exc:
            self._storage_failed(exc)
            return
        self.received_bytes += len(data)
        self._since_break += len(data)
        if not self._stopping:
            self._process(self.parser.feed(data))

    def _break(self, reason: str, force: bool) -> None:
        if self.storage_error:
            return
        self._process(self.parser.flush())
        if not (force or self._since_break):
            return
        try:
            self._write(DEVICE_MARKER)
        except OSError as exc:
            self._storage_failed(exc)
            return
        self.received_bytes += len(DEVICE_MARKER)
        self._since_break = 0
        log.info("live session %s: device break (%s)", self.session_id, reason)
        self._process(self.parser.feed(DEVICE_MARKER))

    def _storage_failed(self, exc: OSError) -> None:
        self.storage_error = f"the server could not store the stream ({self.path}): {exc}"
        log.error("live session %s: %s", self.session_id, self.storage_error)
        closed = StreamClosed(self.storage_error)
        closed.status_code = 503
        self.inbox.close(closed)
        self.hub.publish(self.session_id, {"type": "error", "status": 503, "detail": self.storage_error})

    def _process(self, batch: ParsedBatch) -> None:
        self.stats = batch.stats
        for s in (batch.upper_arm, batch.forearm):
            if s.n_samples and (self.t_last_s is None or s.t_s[-1] > self.t_last_s):
                self.t_last_s = float(s.t_s[-1])
        if batch.n_samples and self.analyze:
            t0 = time.perf_counter()
            try:
                new = self.analyzer.feed(batch)
            except Exception as exc:  # the stream goes on (and is stored); the job analyses it all at the end
                log.exception("live session %s: the online analysis failed", self.session_id)
                self.analysis_error = f"the online analysis failed: {type(exc).__name__}: {exc}"
                new = []
            if new:
                t1 = time.perf_counter()
                self._store(new)
                t2 = time.perf_counter()
                for th in new:
                    self.timings.append((int(th.index), t1 - t0, t2 - t1))
            if not self.replaying:
                self._pose()
        if time.monotonic() - self._last_save > self.settings.stats_save_s:
            self._save_stats()

    def _stats_json(self) -> str:
        return json.dumps(stats_dict(self.stats, self.received_bytes, self.t_last_s), separators=(",", ":"))

    def _save_stats(self) -> None:
        self._last_save = time.monotonic()
        text = self._stats_json()
        if text == self._saved_stats:
            return
        try:
            with self.hub.db.write() as w:
                live_svc.save_stats(w, self.session_id, text)
            self._saved_stats = text
        except Exception:
            log.exception("live session %s: saving the stats failed", self.session_id)

    def _store(self, throws: list) -> None:
        docs, rows = {}, []
        for th in throws:
            if th.index in self.stored_idx:
                continue
            d = throw_to_dict(th, arrays=True)
            docs[int(th.index)] = d
            rows.append(ThrowRow(throw_metrics(d), zlib.compress(_json_bytes(d), RESULT_ZLIB_LEVEL)))
        if not rows:
            return
        try:
            with self.hub.db.write() as w:
                stored = live_svc.store_live_throws(w, self.session_id, rows, ANALYSIS_VERSION + LIVE_VERSION_SUFFIX,
                                                    self._stats_json())
                session = live_svc.session_row(w, self.session_id)
        except Exception:
            log.exception("live session %s: storing throws %s failed", self.session_id, sorted(docs))
            self.analysis_error = "storing a throw failed (see the server log); the end-of-session analysis " \
                                  "will have it"
            return
        self._last_save = time.monotonic()
        if session is not None:
            self.session_row = session
        for row in stored:
            self.stored_idx.add(int(row["idx"]))
            self.n_throws = len(self.stored_idx)
            self.hub.publish(self.session_id, {"type": "throw", **ThrowPublic.of(row).model_dump(mode="json"),
                                               "result": docs.get(int(row["idx"]))})

    def _pose(self) -> None:
        now = time.monotonic()
        if now - self._last_pose < self.settings.pose_interval_s:
            return
        self._last_pose = now
        try:
            p = self.analyzer.pose()
        except Exception:
            log.exception("live session %s: the live pose failed", self.session_id)
            return
        if p is None or not (p.moving or self._pose_moving):  # one more after it stops: the arm at rest
            return
        self._pose_moving = bool(p.moving)
        self.hub.publish(self.session_id, {"type": "pose", "t_s": round(float(p.t_s), 6),
                                           "shoulder": np.round(p.p_shoulder_g, 5).tolist(),
                                           "elbow": np.round(p.p_elbow_g, 5).tolist(),
                                           "wrist": np.round(p.p_wrist_g, 5).tolist(), "moving": bool(p.moving)})

    def _finish(self) -> str:
        """In the worker, at the end of the session: flush the parser (a trailing partial line is counted as
        cut off), close the file; returns the final stats JSON."""
        if self.parser.pending_bytes:
            self.stats = self.parser.flush().stats
        self._close_file()
        self.finished = True
        return self._stats_json()

    def _close_file(self) -> None:
        if self._fd >= 0:
            try:
                os.fsync(self._fd)
            except OSError:
                pass
            os.close(self._fd)
            self._fd = -1

    # --------------------------------------------------------------------------------------- lifecycle

    def finish(self) -> str:
        """Stop taking bytes, stop the serial source, write what is queued, close the file (blocks; not on
        the event loop). Returns the final stats JSON."""
        with self._lock:
            self.ending = True
        self.stop_serial()
        fut: concurrent.futures.Future = concurrent.futures.Future()
        self.inbox.put_last(("call", self._finish, fut),
                            StreamClosed(f"live session {self.session_id} is ending"))
        while True:
            try:
                out = fut.result(timeout=1.0)
                break
            except concurrent.futures.TimeoutError:
                if not self._thread.is_alive():
                    raise RuntimeError(f"live session {self.session_id}: the stream worker has stopped") from None
        self.inbox.put_last(("stop",), StreamClosed(f"live session {self.session_id} has ended"))
        self._thread.join(10.0)
        return out

    def shutdown(self) -> None:
        """Server shutdown: stop the source, write and fsync what is queued (not analysed: that happens on
        resume), save the stats, close the file (blocks)."""
        self._stopping = True
        self.stop_serial()
        self.inbox.put_last(("call", self._save_stats, concurrent.futures.Future()),
                            StreamClosed("the server is shutting down"))
        self.inbox.put_last(("stop",), StreamClosed("the server is shutting down"))
        self._thread.join(30.0)
        if self._thread.is_alive():
            log.error("live session %s: the stream worker did not stop", self.session_id)


# -------------------------------------------------------------------------------------------------- hub


class LiveHub:
    """Every live session of this server: runs, sources, subscribers (see the module docstring).

    Args:
        db: the :class:`~throwlab.store.db.Database`; raw: the raw store; runner: the job runner (woken when an
            ended session's job is queued); data_dir: the data folder (stream paths are relative to it);
            live_dir: where new streams' files go.
    """

    def __init__(self, db: Any, raw: Any, runner: Any, data_dir: Path, live_dir: Path,
                 settings: HubSettings = HubSettings()) -> None:
        self.db, self.raw, self.runner = db, raw, runner
        self.data_dir, self.live_dir = Path(data_dir), Path(live_dir)
        self.settings = settings
        self._runs: dict[int, LiveRun] = {}
        # weakly held: a subscription its consumer dropped (a cancelled task) goes away by itself
        self._subs: dict[int, weakref.WeakSet[Subscription]] = collections.defaultdict(weakref.WeakSet)
        self._last_status: dict[int, dict] = {}
        self._open_lock = asyncio.Lock()
        self._end_locks: dict[int, asyncio.Lock] = collections.defaultdict(asyncio.Lock)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._ticker: asyncio.Task | None = None
        self._serial_lock = asyncio.Lock()  # starting, stopping and restarting serial sources, one at a time
        self._prev_signals: dict[int, Any] = {}
        self._closing = False

    # ---------------------------------------------------------------------------------------- lifecycle

    async def start(self) -> None:
        """Remember the loop, remove stream files of sessions that ended (their bytes are in the raw store),
        restart the serial sources that were running when the server last stopped (before the server takes
        requests: their sessions are loaded — the stream file read, re-analysed in each run's worker — and
        the ports opened), start the status ticker and make SIGINT/SIGTERM end the event streams first."""
        self._loop = asyncio.get_running_loop()
        self.live_dir.mkdir(parents=True, exist_ok=True)
        await asyncio.to_thread(self._remove_ended_files)
        if self.settings.serial_ports is not None:
            await self._resume_serial()
        self._ticker = asyncio.create_task(self._tick_loop(), name="throwlab-live-status")
        self._chain_exit_signals()

    async def stop(self) -> None:
        """End every event stream, stop every source, write and close every stream file."""
        self._closing = True
        self._restore_signals()
        if self._ticker is not None:
            self._ticker.cancel()
            await asyncio.gather(self._ticker, return_exceptions=True)
        self._end_streams()
        runs = list(self._runs.values())
        self._runs.clear()
        await asyncio.gather(*(asyncio.to_thread(r.shutdown) for r in runs if not r.finished))

    def _chain_exit_signals(self) -> None:
        """uvicorn waits for open responses before it shuts the app down; an event stream never ends by
        itself, so on SIGINT/SIGTERM the hub ends its streams, then calls uvicorn's own handler."""
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            prev = signal.getsignal(sig)
            if not callable(prev):
                continue

            def handler(signum, frame, prev=prev):
                loop = self._loop
                if loop is not None and not loop.is_closed():
                    loop.call_soon_threadsafe(self._end_streams)
                prev(signum, frame)

            signal.signal(sig, handler)
            self._prev_signals[sig] = (prev, handler)

    def _restore_signals(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig, (prev, mine) in self._prev_signals.items():
            if signal.getsignal(sig) is mine:
                signal.signal(sig, prev)
        self._prev_signals.clear()

    def _end_streams(self) -> None:
        self._closing = True
        for subs in list(self._subs.values()):
            for s in list(subs):
                s._finish()

    def _remove_ended_files(self) -> None:
        with self.db.read() as r:
            ended = live_svc.ended_stream_files(r)
        for path, size in ended:
            p = self.data_dir / path
            try:
                if p.is_file() and p.stat().st_size == size:
                    p.unlink()
            except OSError:
                log.warning("could not remove %s (its session has ended)", p)

    # ----------------------------------------------------------------------------------------- events

    def subscribe(self, session_id: int) -> Subscription:
        """Events of one live session from now on (on the event loop): ``{"type": "throw", …ThrowPublic,
        "result": contract throw}``, ``{"type": "pose", "t_s", "shoulder", "elbow", "wrist", "moving"}``,
        ``{"type": "status", …LiveSession}``, ``{"type": "ended", "job_id"}``, and ``{"type": "error",
        "status": 503, "detail"}`` when storing the stream failed (the sources stop). Close it when done."""
        sub = Subscription(self, session_id)
        if self._closing:
            sub._finish()
            return sub
        self._subs[session_id].add(sub)
        return sub

    def _unsubscribe(self, sub: Subscription) -> None:
        subs = self._subs.get(sub.session_id)
        if subs is not None:
            subs.discard(sub)
            if not subs:
                self._subs.pop(sub.session_id, None)
                self._last_status.pop(sub.session_id, None)

    def publish(self, session_id: int, event: dict) -> None:
        """Hand ``event`` to the session's subscribers (from any thread)."""
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        try:
            on_loop = asyncio.get_running_loop() is loop
        except RuntimeError:
            on_loop = False
        if on_loop:
            self._fanout(session_id, event)
            return
        try:
            loop.call_soon_threadsafe(self._fanout, session_id, event)
        except RuntimeError:  # the loop closed meanwhile
            pass

    def _fanout(self, session_id: int, event: dict) -> None:
        for s in list(self._subs.get(session_id, ())):
            s._push(event)

    async def _tick_loop(self) -> None:
        while True:
            await asyncio.sleep(self.settings.status_interval_s)
            for sid in list(self._subs):
                try:
                    snap = self.snapshot(sid)
                except Exception:  # one session's bad state must not stop the others' status events
                    log.exception("live session %s: building its status failed", sid)
                    continue
                if snap is not None and snap != self._last_status.get(sid):
                    self._last_status[sid] = snap
                    self._fanout(sid, {"type": "status", **snap})

    # -------------------------------------------------------------------------------------- snapshots

    def run(self, session_id: int) -> LiveRun | None:
        return self._runs.get(session_id)

    def snapshot(self, session_id: int) -> dict | None:
        """The ``LiveSession`` dict of a session this server is running (None when no source has attached
        since the server started — :meth:`describe` covers every session from its database row)."""
        run = self._runs.get(session_id)
        if run is None or run.session_row is None:
            return None
        return self._describe_run(run, run.session_row)

    def describe(self, row: Any) -> dict:
        """The ``LiveSession`` dict of a live session from its ``services.live.LIVE_SELECT`` row, with the
        running state where this server runs it."""
        run = self._runs.get(int(row["id"]))
        if run is not None and row["live_ended_at"] is None:
            run.session_row = dict(row)
            return self._describe_run(run, run.session_row)
        return self._describe_row(row)

    def _describe_run(self, run: LiveRun, row: dict) -> dict:
        if run.replaying:
            analysis = "resuming: re-reading the stored stream"
        else:
            analysis = run.analyzer.status
        errors = [e for e in (run.storage_error, run.analysis_error, run.analyzer.last_error) if e]
        return {"session": SessionPublic.of(row).model_dump(mode="json"), "state": run.state,
                "source": run.source, "device": run.device, "device_detail": run.device_detail,
                "analysis": analysis, "throws": run.n_throws, "last_error": errors[0] if errors else None,
                "alignment": run.analyzer.alignment, "ball_mass_kg": float(run.inputs.ball_mass_kg),
                "stats": stats_dict(run.stats, run.received_bytes, run.t_last_s)}

    def _describe_row(self, row: Any) -> dict:
        stats = json.loads(row["live_stats_json"] or "{}") or stats_dict(None, 0, None)
        ended = row["live_ended_at"] is not None
        if not ended:
            try:
                stats["received_bytes"] = (self.data_dir / row["live_path"]).stat().st_size
            except OSError:
                pass
        state = "ended" if ended else ("idle" if stats.get("received_bytes") else "waiting")
        analysis = (f"ended: the whole stream is analysed by job {row['job_id']}" if ended else
                    "paused: the online analysis resumes when a source attaches")
        return {"session": SessionPublic.of(row).model_dump(mode="json"), "state": state, "source": None,
                "device": None, "device_detail": None, "analysis": analysis, "throws": int(row["n_throws"]),
                "last_error": None, "alignment": None, "ball_mass_kg": float(row["live_ball_mass_kg"]),
                "stats": stats}

    # -------------------------------------------------------------------------------------------- runs

    async def open_run(self, session_id: int, analyze: bool = True) -> LiveRun:
        """The session's run, loading it (re-reading its stored stream) if this server has not yet;
        ``analyze`` False: only to end it (see :class:`LiveRun`)."""
        async with self._open_lock:
            run = self._runs.get(session_id)
            if run is not None and run.storage_error and not run.ending:  # start again from what is on disk
                await asyncio.to_thread(run.shutdown)
                run = None
            if run is None or run.finished:
                if self._closing:
                    raise Unavailable("the server is shutting down")
                run = await asyncio.to_thread(self._load_run, session_id, analyze)
                self._runs[session_id] = run
                run.start()
            return run

    def _load_run(self, session_id: int, analyze: bool = True) -> LiveRun:
        with self.db.read() as r:
            inputs = live_svc.run_inputs(r, session_id)
            row = live_svc.session_row(r, session_id)
        if inputs.ended:
            raise live_svc.Gone(f"live session {session_id} has ended")
        path = self.data_dir / inputs.path
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise Unavailable(f"the raw stream file of live session {session_id} ({path}) is missing; the "
                              f"session cannot be resumed") from None
        run = LiveRun(self, inputs, path, data, analyze)
        run.session_row = row
        return run

    async def attach(self, session_id: int, kind: str = WEBSOCKET, label: str = WEBSOCKET) -> LiveRun:
        """Attach a source (Conflict if one is attached; Gone if the session ended); returns the run. A
        websocket taking over a session forgets a serial source remembered for it."""
        run = await self.open_run(session_id)
        run.attach(kind, label)
        if kind == WEBSOCKET:  # best effort: a failure here must not leave the websocket attached unanswered
            try:
                await asyncio.to_thread(self._forget_serial_if_remembered, session_id)
            except Exception:
                log.exception("live session %s: forgetting its remembered serial source failed", session_id)
        return run

    def detach(self, run: LiveRun, label: str = WEBSOCKET) -> None:
        run.detach(label)

    async def stored_bytes(self, run: LiveRun) -> int:
        """The stream's stored size once everything queued before now is written (for a ``hello``)."""
        return await asyncio.wrap_future(run.call(lambda: run.received_bytes))

    async def start_serial(self, session_id: int, port: str, baudrate: int) -> LiveRun:
        """Start a server-side serial source and remember it (a restarted server starts it again). Conflict
        if another live session reads that port."""
        async with self._serial_lock:
            run = await self._start_serial(session_id, port, baudrate)
            await asyncio.to_thread(self._remember_serial, session_id, port, baudrate)
            return run

    async def _start_serial(self, session_id: int, port: str, baudrate: int) -> LiveRun:
        device = serial_device(port)
        other = next((r for r in self._runs.values() if r.serial_device == device and r.session_id != session_id
                      and not r.finished), None)
        if other is not None:
            raise Conflict(f"{port} is already streaming into live session {other.session_id}; stop it there "
                           f"first (one session per port)")
        run = await self.open_run(session_id)
        run.start_serial(port, baudrate)
        return run

    async def stop_serial(self, session_id: int) -> bool:
        """Stop the session's serial source and forget it; whether one ran."""
        async with self._serial_lock:
            run = self._runs.get(session_id)
            ran = False if run is None else await asyncio.to_thread(run.stop_serial)
            await asyncio.to_thread(self._remember_serial, session_id, None, None)
            return ran

    def _forget_serial_if_remembered(self, session_id: int) -> None:
        with self.db.read() as r:
            remembered = any(sid == session_id for sid, _, _ in live_svc.serial_sources(r))
        if remembered:
            self._remember_serial(session_id, None, None)

    def _remember_serial(self, session_id: int, port: str | None, baudrate: int | None) -> None:
        with self.db.write() as w:
            live_svc.remember_serial(w, session_id, port, baudrate)

    async def _resume_serial(self) -> None:
        """Start again the serial sources that ran when the server stopped (a crash or a restart must not
        leave the bullpen's receiver unread). A port no longer allowed is forgotten, with a warning; a port
        not plugged in yet is waited for, as after an unplug."""
        remembered = await asyncio.to_thread(self._remembered_serial)
        if remembered:
            log.warning("restarting %d serial source(s) of live sessions %s (their streams are re-read first)",
                        len(remembered), ", ".join(str(sid) for sid, _, _ in remembered))
        newest = {serial_device(port): session_id for session_id, port, _ in remembered}  # one per device
        for session_id, port, baudrate in remembered:
            why = None
            if newest[serial_device(port)] != session_id:
                why = f"live session {newest[serial_device(port)]} was started on that device later"
            else:
                try:
                    live_svc.check_serial_port(port, self.settings.serial_ports, must_exist=False)
                except Invalid as exc:
                    why = exc.detail
            if why is None:
                try:
                    async with self._serial_lock:
                        await self._start_serial(session_id, port, baudrate)
                    log.info("live session %s: serial source %s restarted after the server restart", session_id,
                             port)
                    continue
                except Exception as exc:  # the stream file is gone, the port settings fail
                    why = f"{type(exc).__name__}: {exc}"
            log.warning("live session %s: not restarting its serial source %s: %s", session_id, port, why)
            try:
                await asyncio.to_thread(self._remember_serial, session_id, None, None)
            except Exception:  # the server starts anyway; the next start-up decides again
                log.exception("live session %s: forgetting its serial source failed", session_id)

    def _remembered_serial(self) -> list[tuple[int, str, int]]:
        with self.db.read() as r:
            return live_svc.serial_sources(r)

    # --------------------------------------------------------------------------------------------- end

    async def end(self, session_id: int, user_id: int | None) -> int:
        """End a live session (see the module docstring); returns its analysis job's id. Shielded: a caller
        that goes away does not leave it half done."""
        return await asyncio.shield(self._end(session_id, user_id))

    async def _end(self, session_id: int, user_id: int | None) -> int:
        async with self._end_locks[session_id]:
            run = await self.open_run(session_id, analyze=False)  # a run not loaded yet: its job analyses it
            try:
                stats_json = await asyncio.to_thread(run.finish)
                job_id = await asyncio.to_thread(self._store_end, run, stats_json, user_id)
            except BaseException:
                self._runs.pop(session_id, None)  # finished: a later attach or end reloads it from the file
                raise
            self._runs.pop(session_id, None)
            self._end_locks.pop(session_id, None)
        self.runner.wake()
        log.info("live session %s ended: %d bytes, analysis job %s", session_id, run.received_bytes, job_id)
        self._fanout(session_id, {"type": "ended", "job_id": job_id})
        try:
            await asyncio.to_thread(run.path.unlink, True)
        except OSError:
            log.warning("could not remove %s after ending live session %s", run.path, session_id)
        return job_id

    def _store_end(self, run: LiveRun, stats_json: str, user_id: int | None) -> int:
        data = run.path.read_bytes()
        session_json = json.dumps({"athlete": run.athlete_json, "ball_mass_kg": run.inputs.ball_mass_kg},
                                  indent=1).encode() + b"\n"
        files = [(live_svc.STREAM_FILE, self.raw.put(data), len(data)),
                 (live_svc.SESSION_FILE, self.raw.put(session_json), len(session_json))]
        if run.calibration_json is not None:
            files.append((live_svc.CALIBRATION_FILE, self.raw.put(run.calibration_json), len(run.calibration_json)))
        digest = bundle_digest({name: sha for name, sha, _ in files})
        with self.db.write() as w:
            return live_svc.finish_live(w, self.runner.queue, run.session_id, user_id, files, digest, stats_json)


async def iterate(sub: Subscription) -> AsyncIterator[dict]:
    """``async for ev in iterate(sub)`` that closes ``sub`` at the end (a convenience for generators)."""
    try:
        async for ev in sub:
            yield ev
    finally:
        sub.close()


__all__ = ["HubSettings", "LiveHub", "LiveRun", "StreamClosed", "Subscription", "prior_of",
           "stats_dict"]
