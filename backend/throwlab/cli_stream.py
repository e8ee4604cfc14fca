"""``throwlab stream``: forward a serial receiver's protocol lines to a live session on a throwlab server.

Register it with :func:`add_stream_parser`. The command creates the live session (``POST /api/v1/live``, or
takes an existing one with ``--resume``), opens the websocket ``/api/v1/live/{id}`` (``docs/live_api.md``),
forwards the serial bytes verbatim as binary frames, reports the device coming and going as control
messages, prints each throw the server stores, and on SIGINT/SIGTERM ends the session (``POST
/api/v1/live/{id}/end``) unless ``--no-end``.

How it is built:

- One thread runs :class:`~throwlab.live.serial_source.SerialSource` (it reads, reconnects after an unplug
  and parses locally, which gives the status line and the malformed-line reports). Its batches' ``raw``
  bytes and its status changes are handed to the event loop in order.
- :class:`Outbox` keeps what the server should have stored and has not yet acknowledged, numbered in the
  server's byte offsets of the session's raw stream file — including the comment line the server appends
  when told that the device disconnected (:data:`DEVICE_MARKER`). The websocket's ``hello`` says how many
  bytes the server holds (``received_bytes``); the outbox resends from exactly there after any break, so no
  byte is sent twice or left out. ``stats`` messages acknowledge durable bytes and trim the outbox. With a
  local copy (``--save``, :class:`LocalCopy`) the outbox keeps at most ``max_memory_bytes`` in memory and
  reads older unacknowledged bytes back from the copy, so a long server outage costs disk, not memory.
- The event loop owns one websocket at a time and reconnects with exponential backoff (0.25 s … 5 s).
  Frames end at line boundaries (a line is split only when a single line is longer than a frame).

With ``--save DIR`` the command also keeps a local copy: ``DIR/live_stream.txt`` holds the bytes of the
server's raw stream from this run on (the device's bytes as read, :data:`DEVICE_MARKER` where it went away;
after this command was killed and resumed into the same folder, possibly also bytes the server never got),
appended and fsynced about once a second; ``DIR/session.json`` the athlete's body and the ball mass and
``DIR/calibration.json`` the setup's sensor calibrations — a session bundle ``throwlab analyze DIR`` reads,
or that can be uploaded, if the server never gets the rest.

Exit codes: 0 the session was ended (or left live with ``--no-end``) with every byte stored; 1 the stream
stopped with bytes the server did not store, or the session was ended elsewhere, or ending it failed; 2 bad
input or a refusal before streaming (options, token, athlete, session, the server unreachable at the start).
Heavy modules (numpy, httpx, websockets) are imported inside the command, so ``--help`` answers at once.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

#: What the server appends to the raw stream when the client reports ``{"type": "device", "state":
#: "disconnected"}`` (``docs/live_api.md``, life of a live session, step 3): the line cut off by the
#: disconnect then reads as malformed, never as a sample.
DEVICE_MARKER = b"\n# throwlab: device disconnected\n"
API = "/api/v1"

EPILOG = """\
Plug the IMUs' receiver into this machine; it must send the live line protocol (one line per sample per
sensor: upper_arm|forearm,seq,time_s,gx,gy,gz,ax,ay,az[,mx,my,mz] in s, deg/s, g, uT; see
docs/live_protocol.md). This command creates a live session on the server for the athlete, forwards the
bytes exactly as received over the websocket /api/v1/live/{id}, and prints each throw as the server finds it
(peak elbow varus and shoulder internal-rotation torque, peak IR velocity, quality). Unplugging the receiver
or the server going away does not end the session: it reconnects to both and resends what the server had
not stored. Ctrl+C ends the session, which queues the full analysis of the whole stream, and prints the
session, the analysis job and the dashboard link. The status line (samples, malformed lines, lost samples)
shows on a terminal only.

example:
  export THROWLAB_TOKEN=tl_...        # once; see "token" below
  throwlab stream --serial /dev/ttyUSB0 --athlete 3 --server http://192.168.1.20:8000

token: a bearer token of a user who may upload for the athlete (a coach, staff, or the player), made with
POST /api/v1/auth/tokens while logged in; it is shown only once:
  curl -c jar -H 'Content-Type: application/json' -d '{"email": "me@team", "password": "..."}' \\
       http://127.0.0.1:8000/api/v1/auth/login                    # answers {"csrf_token": "...", ...}
  curl -b jar -H 'X-CSRF-Token: <csrf_token>' -H 'Content-Type: application/json' \\
       -d '{"name": "bullpen laptop"}' http://127.0.0.1:8000/api/v1/auth/tokens    # answers {"token": ...}

local copy: with --save DIR the stream is also kept on this machine, as a session bundle (DIR/live_stream.txt,
the server's stream file from this run on; DIR/session.json, the athlete's body and the ball mass;
DIR/calibration.json, the setup's sensor calibrations if any). If the server is lost for good: throwlab
analyze DIR, or upload DIR's files for the athlete (a session without its own alignment trial needs its
sensor setup: upload it through the API with setup_id and the session's recorded_at). While the server is
away, what it has not stored is held in memory (about 12 MB a minute at 1 kHz) — with --save at most 32 MB
of it, the newest; the rest is read back from DIR when the server returns.

exit codes: 0 ended (or left live with --no-end) with every byte stored; 1 bytes left unstored, or the
session was ended elsewhere; 2 bad options, token, athlete or session, or the server unreachable at start.
"""


def _fail(message: str) -> int:
    print(f"throwlab: error: {message}", file=sys.stderr)
    return 2


# ----------------------------------------------------------------------------------------------- outbox


def marker_size(state: str) -> int:
    """Bytes the server appends to the raw stream for a device message: :data:`DEVICE_MARKER` on every
    ``"disconnected"`` (``docs/live_api.md``; ``LiveRun.device_message``), nothing for ``"connected"``."""
    return len(DEVICE_MARKER) if state == "disconnected" else 0


@dataclass
class _Item:
    """One entry of the outbox: protocol bytes, or a control message taking ``size`` bytes of the stream."""

    offset: int                   # server offset of its first byte
    size: int                     # bytes it takes in the server's stream
    data: bytes | None = None     # protocol bytes (binary frames); None when spilled (read back from fpos)
    control: dict | None = None   # a device message (text frame)
    fpos: int | None = None       # where the bytes are in the local copy (``--save``), if they are


class Outbox:
    """The stream as the server should store it, from the first byte it has not acknowledged.

    Offsets are byte positions in the session's raw stream file on the server. Data bytes take their
    length; a device-disconnected message takes :func:`marker_size` bytes (the comment line the server
    appends). Owned by one thread (the event loop).

    Args:
        acked: the server's stream size when the outbox starts (the first ``hello``'s ``received_bytes``).
        read_back: ``(fpos, size) -> bytes`` from the local copy (``--save``); with it, protocol bytes held
            beyond ``max_memory_bytes`` are dropped from memory, oldest first, and read back when (re)sent —
            so a long server outage costs disk, not memory. Without it everything unacknowledged is held.
        max_memory_bytes: see ``read_back``.

    Attributes:
        acked: offset up to which the server has acknowledged durable storage.
        end: offset after everything queued.
        warnings: things that went wrong in the bookkeeping (e.g. the server lost acknowledged bytes).
    """

    def __init__(self, acked: int, read_back: Callable[[int, int], bytes] | None = None,
                 max_memory_bytes: int = 32 << 20) -> None:
        self.acked = acked
        self.end = acked
        self.warnings: list[str] = []
        self.memory_bytes = 0  # protocol bytes held in memory
        self._read_back, self._max_memory = read_back, max_memory_bytes
        self._spilled = 0      # items before this index (from _head) hold no bytes in memory
        self._items: list[_Item | None] = []
        self._head = 0    # index of the first kept item (those before it are acknowledged, released)
        self._next = 0    # index of the first item not completely sent on this connection
        self._pos = acked  # offset of the next byte to send (inside item _next when that is data)

    @property
    def unsent_bytes(self) -> int:
        return self.end - self._pos

    @property
    def unacked_bytes(self) -> int:
        return self.end - self.acked

    def has_unsent(self) -> bool:
        return self._next < len(self._items)

    def add_data(self, data: bytes, fpos: int | None = None) -> None:
        """Queue protocol bytes (verbatim); ``fpos``: where they start in the local copy, if kept there."""
        if data:
            self._items.append(_Item(self.end, len(data), data=bytes(data), fpos=fpos))
            self.end += len(data)
            self.memory_bytes += len(data)
            if self._read_back is not None and self.memory_bytes > self._max_memory:
                self._spill(self._max_memory // 2)

    def _spill(self, target: int) -> None:
        """Drop the oldest kept bytes that the local copy holds until at most ``target`` are in memory."""
        items = self._items
        i = max(self._head, self._spilled)
        while self.memory_bytes > target and i < len(items):
            it = items[i]
            if it.data is not None and it.fpos is not None:
                self.memory_bytes -= len(it.data)
                it.data = None
            i += 1
        self._spilled = i

    def _bytes(self, it: _Item, start: int, size: int) -> bytes | memoryview:
        if it.data is not None:
            return memoryview(it.data)[start:start + size]
        return self._read_back(it.fpos + start, size)

    def add_device(self, state: str, detail: str) -> None:
        """Queue a device message (``state`` ``"connected"`` or ``"disconnected"``)."""
        size = marker_size(state)
        self._items.append(_Item(self.end, size, control={"type": "device", "state": state, "detail": detail}))
        self.end += size

    def acknowledge(self, received: int) -> None:
        """The server holds the stream up to ``received`` durably: forget what was sent before it."""
        if received <= self.acked:
            return
        if received > self.end:
            self.warnings.append(f"the server acknowledged {received} bytes but only {self.end} were sent")
            received = self.end
        self.acked = received
        items = self._items
        while self._head < self._next:
            it = items[self._head]
            if it.offset + it.size <= received:
                if it.data is not None:
                    self.memory_bytes -= len(it.data)
                items[self._head] = None  # released
                self._head += 1
            else:
                break
        if self._head > 1024 and self._head * 2 > len(items):
            del items[:self._head]
            self._next -= self._head
            self._spilled = max(0, self._spilled - self._head)
            self._head = 0

    def rewind(self, received: int) -> int:
        """A new connection: the server holds ``received`` bytes. Resend from there; returns bytes to resend.

        ``received`` below what was acknowledged means the server lost stored bytes; above what was sent,
        that bytes came from elsewhere. Both are reported in :attr:`warnings` and the outbox is re-based
        at ``received`` (what it still holds is sent after it).
        """
        if received < self.acked or received > self.end:
            what = ("lost bytes it had acknowledged" if received < self.acked else
                    "holds bytes this stream did not send")
            self.warnings.append(f"the server {what} (it holds {received}, this stream expected "
                                 f"{self.acked}–{self.end}); sending what is kept from offset {received}")
            shift = received - self.acked
            for it in self._items[self._head:]:
                it.offset += shift
            self.acked, self.end = received, self.end + shift
        else:
            self.acknowledge(received)
        # the first kept item that is not wholly before `received` (a size-0 message at it is resent)
        i = self._head
        while i < len(self._items):
            it = self._items[i]
            if it.offset + it.size > received or (it.size == 0 and it.offset >= received):
                break
            i += 1
        self._next = i
        self._pos = received
        return self.end - received

    def take(self, max_frame: int, max_total: int = 1 << 22) -> list[bytes | dict]:
        """The next frames to send, in order: ``bytes`` (binary frames of at most ``max_frame`` bytes, cut
        after a newline where possible) and ``dict`` (control messages). Marks them sent; stops after about
        ``max_total`` bytes (call again for the rest)."""
        out: list[bytes | dict] = []
        buf = bytearray()
        total = 0
        items = self._items
        while self._next < len(items) and total < max_total:
            it = items[self._next]
            if it.control is not None:
                if buf:
                    out.append(bytes(buf))
                    buf.clear()
                if self._pos <= it.offset:  # not yet applied by the server (a marker cut in half is)
                    out.append(it.control)
                self._pos = it.offset + it.size
                self._next += 1
                continue
            start = self._pos - it.offset
            piece = self._bytes(it, start, min(it.size - start, max_total - total))
            buf += piece
            total += len(piece)
            self._pos += len(piece)
            if self._pos == it.offset + it.size:
                self._next += 1
            while len(buf) >= max_frame:
                cut = buf.rfind(b"\n", 0, max_frame) + 1 or max_frame
                out.append(bytes(buf[:cut]))
                del buf[:cut]
        if buf:
            out.append(bytes(buf))
        return out


# ------------------------------------------------------------------------------------------- local copy


class LocalCopy:
    """``throwlab stream --save DIR``: the stream as the server stores it, kept on this machine too.

    ``DIR/live_stream.txt`` gets every byte appended as read (markers included); a thread fsyncs it every
    ``sync_s`` seconds while it grows (never on the event loop) and :meth:`close` does a last time.
    ``DIR/session.json`` (and ``DIR/calibration.json``, the setup's sensor calibrations, when there are any)
    are written once, atomically. A folder that already holds a stream is appended to (``--resume`` into the
    same folder continues it). The :class:`Outbox` reads bytes it dropped from memory back from here
    (:meth:`read`).
    """

    STREAM = "live_stream.txt"
    SESSION = "session.json"
    CALIBRATION = "calibration.json"

    def __init__(self, folder: str | os.PathLike, session_doc: dict, sync_s: float = 1.0,
                 calibration_doc: dict | None = None) -> None:
        import json
        import threading
        from pathlib import Path

        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.stream, self.session = self.folder / self.STREAM, self.folder / self.SESSION
        docs = [(self.session, session_doc)] + ([(self.folder / self.CALIBRATION, calibration_doc)]
                                                 if calibration_doc else [])
        for path, doc in docs:
            tmp = path.with_name(path.name + ".tmp")
            tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
            os.replace(tmp, path)
        self.files = [self.stream.name] + [p.name for p, _ in docs]
        self._fd = os.open(self.stream, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        self._rfd = os.open(self.stream, os.O_RDONLY)
        self.size = os.fstat(self._fd).st_size
        self.failed: str | None = None  # why appending stopped (the file stays readable)
        self._synced_size = self.size
        self._stop = threading.Event()
        self._syncer = threading.Thread(target=self._sync_loop, args=(sync_s,), daemon=True, name="local-copy-sync")
        self._syncer.start()

    def append(self, data: bytes) -> int:
        """Append ``data``; returns where it starts in the file. On OSError (a full disk) the file may hold
        part of ``data`` — later bytes are not appended (see ``Streamer._keep``)."""
        at = self.size
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
            self.size += n
        return at

    def _sync_loop(self, sync_s: float) -> None:
        while not self._stop.wait(sync_s):
            size = self.size
            if size != self._synced_size:
                try:
                    os.fsync(self._fd)
                except OSError as exc:
                    self.failed = self.failed or f"{type(exc).__name__}: {exc}"
                    return
                self._synced_size = size

    def read(self, fpos: int, size: int) -> bytes:
        """``size`` bytes from ``fpos`` (what :meth:`append` wrote there)."""
        out = os.pread(self._rfd, size, fpos)
        if len(out) != size:
            raise OSError(f"the local copy {self.stream} is shorter than what was written to it")
        return out

    def close(self) -> None:
        if self._fd >= 0:
            self._stop.set()
            self._syncer.join(10.0)
            try:
                os.fsync(self._fd)
            except OSError:
                pass
            os.close(self._fd)
            os.close(self._rfd)
            self._fd = -1


# ------------------------------------------------------------------------------------------------ output


class Console:
    """Throws on stdout; events on stderr; the status line on stderr when it is a terminal, redrawn in place."""

    def __init__(self, status_enabled: bool) -> None:
        self.status_enabled = status_enabled
        self._status_shown = False

    def _clear(self) -> None:
        if self._status_shown:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()
            self._status_shown = False

    def out(self, line: str) -> None:
        self._clear()
        print(line, flush=True)

    def err(self, line: str) -> None:
        self._clear()
        print(line, file=sys.stderr, flush=True)

    def status(self, text: str) -> None:
        if self.status_enabled:
            sys.stderr.write(f"\r\033[K{text}")
            sys.stderr.flush()
            self._status_shown = True

    def close(self) -> None:
        self._clear()


THROW_HEADER = f"{'throw':<6}{'#':>3} {'start s':>9} {'varus N·m':>10} {'sh. IR N·m':>11} {'IR °/s':>7}  quality"


def format_throw(th: dict) -> str:
    """One throw (``ThrowPublic``) as a line under :data:`THROW_HEADER`."""
    def num(key: str, fmt: str) -> str:
        v = th.get(key)
        return "—" if v is None else format(v, fmt)

    flag = "  flagged" if th.get("flagged") else ""
    return (f"{'throw':<6}{th['index']:>3} {th['start_s']:9.2f} {num('peak_elbow_varus_torque_nm', '.1f'):>10} "
            f"{num('peak_shoulder_ir_torque_nm', '.1f'):>11} {num('peak_ir_velocity_dps', '.0f'):>7}  "
            f"{th['quality']}{flag}")


def format_malformed(m) -> str:
    """A rejected line (``MalformedLine``) reported by its line number in the device's stream."""
    return f"throwlab: malformed line {m.line_no} ({m.reason}): {m.message} — {m.excerpt}"


# ---------------------------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class StreamSettings:
    """What ``throwlab stream`` does (the command's options, checked).

    Attributes:
        port: serial device path or pyserial URL.
        baudrate: for real UARTs (USB CDC ignores it).
        server: base URL, ``http(s)://host:port`` (no trailing slash).
        token: bearer token.
        athlete_id, setup_id, ball_mass_kg: for a new session (None: the server's default).
        resume: an existing live session to continue instead of creating one.
        end: end the session on SIGINT/SIGTERM (False: leave it live, to resume later).
        batch_s: how long the sender waits for more bytes before sending a small frame, s.
        frame_bytes: largest binary frame, bytes.
        backoff_s: first and longest wait between reconnection attempts to the server, s.
        drain_timeout_s: at the end, how long to wait for the server to store what is left, s.
        status_every_s: status line refresh period (terminal only), s.
        save_dir: where to keep the local copy (``live_stream.txt`` + ``session.json``); None: none.
        save_sync_s: how often the local copy is fsynced, s.
        max_memory_bytes: with a local copy, unacknowledged bytes held in memory beyond this are read back from
            the copy when sent (a long server outage costs disk, not memory); without one all are held.
    """

    port: str
    server: str
    token: str
    baudrate: int = 921600
    athlete_id: int | None = None
    setup_id: int | None = None
    ball_mass_kg: float | None = None
    resume: int | None = None
    end: bool = True
    batch_s: float = 0.005
    frame_bytes: int = 65536
    backoff_s: tuple[float, float] = (0.25, 5.0)
    drain_timeout_s: float = 20.0
    status_every_s: float = 0.25
    save_dir: str | None = None
    save_sync_s: float = 1.0
    max_memory_bytes: int = 32 << 20

    @property
    def ws_url(self) -> str:
        return "ws" + self.server[len("http"):]


class Refused(Exception):
    """The server refuses this client for good (token, session): the run stops with ``exit_code``."""

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class _Retry(Exception):
    """A connection attempt failed in a way worth trying again (``busy``: another source is attached)."""

    def __init__(self, message: str, busy: bool = False) -> None:
        super().__init__(message)
        self.busy = busy


# ---------------------------------------------------------------------------------------------- streamer


class Streamer:
    """One run of ``throwlab stream`` (see the module docstring). :meth:`run` returns the exit code.

    Everything but the serial thread runs on one asyncio loop; the thread hands its batches and status
    changes over with ``call_soon_threadsafe``, so the :class:`Outbox` has one owner.
    """

    def __init__(self, settings: StreamSettings, console: Console) -> None:
        self.s = settings
        self.con = console
        self.session_id: int | None = None
        self.outbox: Outbox | None = None
        self.device_state = "waiting"     # waiting (never seen) | connected | disconnected
        self.server_state = "connecting"
        self.local_stats = None           # the serial parser's ParseStats: the device's stream as read
        self.shown_throws: set[int] = set()
        self._header_shown = False
        self._shown_examples: dict[str, int] = {}
        self._waiting_reported = False
        self._ended_job: int | None = None
        self._fatal: str | None = None    # why the run stopped by itself
        self._fatal_code = 1
        self._no_end = False              # the session cannot or must not be ended by us
        self._last_error: str | None = None
        self._input_closed = False
        self._warned = 0
        self._catch_up = None             # the task printing throws stored while the websocket was down
        self._copy: LocalCopy | None = None
        self._copy_failure_told = False

    @property
    def n_throws(self) -> int:
        return len(self.shown_throws)

    def _stop_with(self, message: str, code: int, no_end: bool = False) -> None:
        if self._fatal is None:
            self._fatal, self._fatal_code = message, code
        self._no_end = self._no_end or no_end
        self._stopping.set()
        self._finished.set()

    # --------------------------------------------------------------------------------- serial thread

    def _serial_thread(self, loop, stop) -> None:
        from .live.serial_source import SerialSource

        def hand_over(fn, *args) -> None:
            try:
                loop.call_soon_threadsafe(fn, *args)
            except RuntimeError:  # the loop has closed: the run is over
                stop.set()

        source = SerialSource(self.s.port, self.s.baudrate)
        try:
            source.run(lambda b: hand_over(self._on_batch, b.raw, b.malformed, b.stats), stop,
                       lambda status: hand_over(self._on_device, status))
        except Exception as exc:  # noqa: BLE001 - report it rather than hang with a dead reader
            hand_over(self._serial_failed, f"serial port {self.s.port}: {type(exc).__name__}: {exc}")

    def _serial_failed(self, message: str) -> None:
        """The reader thread died: stop as on Ctrl+C (what was read still reaches the server), exit code 1."""
        if self._fatal is None:
            self._fatal, self._fatal_code = message, 1
        self._stopping.set()

    def _on_batch(self, raw: bytes, malformed, stats) -> None:
        self.local_stats = stats
        if raw:
            self.outbox.add_data(raw, self._keep(raw))
            self._wake.set()
        for m in malformed:
            n = self._shown_examples.get(m.reason, 0)
            if n < 5:
                self.con.err(format_malformed(m))
            elif n == 5:
                self.con.err(f"throwlab: more {m.reason} lines are counted (in the status line and the summary), "
                             f"not shown")
            self._shown_examples[m.reason] = n + 1

    def _on_device(self, status: str) -> None:
        if status == "connected":
            self.device_state = "connected"
            self.con.err(f"device connected: {self.s.port}")
            self.outbox.add_device("connected", self.s.port)
            self._wake.set()
        elif status.startswith("disconnected"):
            reason = status.partition(": ")[2]
            if self.device_state == "connected":
                self.device_state = "disconnected"
                self._add_disconnected("throwlab stream stopped" if reason == "stopped" else reason)
                self._wake.set()
                if reason != "stopped":
                    self.con.err(f"device disconnected: {reason}; waiting for it to come back")
            elif self.device_state == "waiting" and not self._waiting_reported:
                self._waiting_reported = True
                self.con.err(f"waiting for the device at {self.s.port} ({reason})")

    def _add_disconnected(self, detail: str) -> None:
        """Tell the server the device went away (it appends the marker; so does the local copy)."""
        self.outbox.add_device("disconnected", detail)
        self._keep(DEVICE_MARKER)

    def _keep(self, data: bytes) -> int | None:
        """Append to the local copy; where it starts there, or None (no copy, or it failed: the stream goes on
        to the server, and these bytes stay in memory until it has them)."""
        copy = self._copy
        if copy is None:
            return None
        if copy.failed is None:
            try:
                return copy.append(data)
            except OSError as exc:
                copy.failed = f"{type(exc).__name__}: {exc}"
        if not self._copy_failure_told:  # here, or in its fsync thread
            self._copy_failure_told = True
            self.con.err(f"throwlab: error: the local copy in {copy.folder}/ stopped ({copy.failed}); it holds the "
                         f"stream up to about here, and streaming to the server goes on")
        return None

    async def _open_copy(self, client, live: dict) -> "LocalCopy":
        from .formats.bundle import DEFAULT_BALL_MASS_KG

        session = live["session"]
        athlete = await self._http(client, "GET", f"/athletes/{session['athlete_id']}")
        ball = live.get("ball_mass_kg")  # what the server analyses with (a server that does not say: its default)
        doc = {"athlete": athlete["body"], "ball_mass_kg": DEFAULT_BALL_MASS_KG if ball is None else float(ball)}
        calibration = {}  # what the server applies: the newest calibration of each of the setup's sensors
        if session.get("setup_id") is not None:
            try:
                setup = await self._http(client, "GET", f"/setups/{session['setup_id']}")
                for imu in ("upper_arm", "forearm"):
                    sensor = setup.get(f"{imu}_sensor_id")
                    if sensor is not None:
                        page = await self._http(client, "GET", f"/sensors/{sensor}/calibrations",
                                                params={"limit": 1})
                        if page.get("items"):
                            calibration[imu] = page["items"][0]["calibration"]
            except (Refused, ConnectionError) as exc:  # the copy is still worth keeping
                calibration = {}
                self.con.err(f"throwlab: the setup's sensor calibrations could not be read ({exc}); the local copy "
                             f"has no {LocalCopy.CALIBRATION}")
        copy = LocalCopy(self.s.save_dir, doc, self.s.save_sync_s, calibration or None)
        self.con.err(f"keeping a local copy in {copy.folder}/ ({', '.join(copy.files)})")
        return copy

    # ------------------------------------------------------------------------------------------ HTTP

    async def _http(self, client, method: str, path: str, **kw):
        """A JSON API call. Raises :class:`Refused` (the server's own words) on 4xx, ConnectionError else."""
        import httpx

        try:
            r = await client.request(method, path, **kw)
        except httpx.HTTPError as exc:
            raise ConnectionError(f"cannot reach the server at {self.s.server} ({type(exc).__name__}: "
                                  f"{exc})") from exc
        if r.status_code < 400:
            return r.json() if r.content else None
        try:
            detail = r.json().get("detail", r.text)
        except ValueError:
            detail = r.text.strip()[:300]
        if isinstance(detail, list):  # FastAPI's validation errors
            detail = "; ".join(f"{'.'.join(map(str, d.get('loc', [])[1:]))}: {d.get('msg')}" for d in detail)
        if r.status_code == 401:
            raise Refused(f"the server refused the token: {detail} (check --token or THROWLAB_TOKEN; make a "
                          f"token with POST {API}/auth/tokens, see throwlab stream --help)")
        if r.status_code < 500:
            raise Refused(f"{method} {API}{path}: {r.status_code} {detail}")
        raise ConnectionError(f"{method} {API}{path}: the server answered {r.status_code} {detail}")

    async def _open_session(self, client) -> dict:
        if self.s.resume is not None:
            live = await self._http(client, "GET", f"/live/{self.s.resume}")
            if live.get("state") == "ended":
                raise Refused(f"live session {self.s.resume} has ended; start a new one (without --resume)")
            return live
        from datetime import datetime

        body = {k: v for k, v in (("athlete_id", self.s.athlete_id), ("setup_id", self.s.setup_id),
                                  ("ball_mass_kg", self.s.ball_mass_kg)) if v is not None}
        # this machine's local time with its UTC offset: its calendar day is the day a sensor setup is for
        body["recorded_at"] = datetime.now().astimezone().isoformat(timespec="seconds")
        return await self._http(client, "POST", "/live", json=body)

    async def _catch_up_throws(self, client) -> None:
        """Print stored throws not shown yet (stored while the websocket was down)."""
        try:
            page = await self._http(client, "GET", "/throws", params={"session_id": self.session_id,
                                                                      "limit": 500})
        except (ConnectionError, Refused):
            return
        for th in sorted(page.get("items", []), key=lambda t: t["index"]):
            self._show_throw(th)

    def _show_throw(self, th: dict) -> None:
        if th["id"] in self.shown_throws:
            return
        self.shown_throws.add(th["id"])
        if not self._header_shown:
            self.con.out(THROW_HEADER)
            self._header_shown = True
        self.con.out(format_throw(th))

    # ------------------------------------------------------------------------------------- websocket

    async def _connect(self):
        """Open the websocket and read its hello. Returns ``(ws, received_bytes)``.

        Raises:
            Refused: the server refuses this client for good (token, no such session, ended).
            _Retry: worth trying again (server down or restarting, another source still attached).
        """
        import json

        from websockets.asyncio.client import connect
        from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidStatus

        url = f"{self.s.ws_url}{API}/live/{self.session_id}"
        try:
            ws = await connect(url, additional_headers={"Authorization": f"Bearer {self.s.token}"},
                               compression=None, ping_interval=5, ping_timeout=10, close_timeout=2,
                               open_timeout=10, max_size=1 << 24)
        except InvalidStatus as exc:
            code = exc.response.status_code
            if code in (401, 403):
                raise Refused(f"the server refused the websocket {url}: HTTP {code}") from exc
            raise _Retry(f"the websocket answered HTTP {code}") from exc
        except (OSError, InvalidHandshake, TimeoutError) as exc:
            raise _Retry(str(exc) or type(exc).__name__) from exc
        try:
            first = json.loads(await ws.recv())
        except (ConnectionClosed, ValueError) as exc:
            await ws.close()
            raise _Retry(f"no hello ({exc})") from exc
        if first.get("type") == "hello":
            return ws, int(first["received_bytes"])
        status, detail = first.get("status"), first.get("detail", first)
        await ws.close()
        if status == 409:
            raise _Retry(f"another source is attached to session {self.session_id}: {detail}", busy=True)
        if status is not None and int(status) >= 500:  # e.g. 503: the server is shutting down or cannot store
            raise _Retry(f"the server cannot take the stream now: {detail}")
        if status == 410:
            raise Refused(f"live session {self.session_id} was ended on the server: {detail}", exit_code=1)
        if status == 401:
            raise Refused(f"the server refused the token: {detail} (check --token or THROWLAB_TOKEN)")
        raise Refused(f"the server refused the stream: {detail}")

    async def _serve(self, ws) -> str:
        """Send and receive on one connection until it closes or the run is finished; returns why it ended."""
        import asyncio

        tasks = [asyncio.ensure_future(c) for c in (self._reader(ws), self._writer(ws), self._finished.wait())]
        done, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        for t in pending:
            t.cancel()
        await asyncio.gather(*pending, return_exceptions=True)
        from websockets.exceptions import ConnectionClosed

        for t in done:
            exc = None if t is tasks[2] else t.exception()
            if exc is not None and not isinstance(exc, (ConnectionClosed, OSError)):
                self.con.err(f"throwlab: internal error on the connection: {type(exc).__name__}: {exc}")
        try:
            await ws.close()  # a normal closure when finished; a no-op when it is broken already
        except Exception:  # noqa: BLE001 - it is broken already
            pass
        if tasks[2] in done:
            return "finished"
        code, reason = ws.close_code, ws.close_reason or self._last_error or ""
        if code in (4401, 4403, 4404, 4422):
            self._stop_with(f"the server closed the stream ({code}): {reason}", 2, no_end=True)
        elif code == 4410:
            self._stop_with(f"live session {self.session_id} was ended on the server", 1, no_end=True)
        return f"close code {code}{': ' + reason if reason else ''}" if code else "the connection broke"

    async def _reader(self, ws) -> None:
        import json

        async for msg in ws:
            if isinstance(msg, bytes):
                continue
            try:
                m = json.loads(msg)
            except ValueError:
                continue
            kind = m.get("type")
            if kind == "stats":
                if "received_bytes" in m:
                    self._ack(int(m["received_bytes"]))
            elif kind == "throw":
                self._show_throw(m.get("throw") or m)
            elif kind == "ended":
                self._ended_job = m.get("job_id")
                if not self._stopping.is_set():
                    self._stop_with(f"live session {self.session_id} was ended on the server (analysis job "
                                    f"{self._ended_job})", 1)
                self._finished.set()
                return
            elif kind == "error":
                self._last_error = str(m.get("detail"))
                self.con.err(f"throwlab: the server says: {self._last_error}")

    def _ack(self, received: int) -> None:
        self.outbox.acknowledge(received)
        self._report_warnings()
        if self._input_closed and self.outbox.acked >= self.outbox.end:
            self._drained.set()

    async def _writer(self, ws) -> None:
        import asyncio
        import json

        while True:
            await self._wake.wait()
            self._wake.clear()
            if self.outbox.unsent_bytes < self.s.frame_bytes // 4 and not self._input_closed:
                await asyncio.sleep(self.s.batch_s)  # gather a few ms into one frame
            while self.outbox.has_unsent():
                try:
                    frames = self.outbox.take(self.s.frame_bytes)
                except OSError as exc:  # reading back from the local copy failed (the disk went away)
                    if self._copy is not None:
                        self._copy.failed = f"{type(exc).__name__}: {exc}"
                    self._stop_with(f"the local copy cannot be read back ({exc}): streaming stops with "
                                    f"{self.outbox.unsent_bytes:,d} bytes the server does not have", 1, no_end=True)
                    return
                for frame in frames:
                    await ws.send(frame if isinstance(frame, bytes) else json.dumps(frame))

    def _report_warnings(self) -> None:
        w = self.outbox.warnings
        while self._warned < len(w):
            self.con.err(f"throwlab: warning: {w[self._warned]}")
            self._warned += 1

    # ------------------------------------------------------------------------------------------- run

    def status_text(self) -> str:
        """The status line: the device's samples, malformed lines and lost samples, what the server holds."""
        st = self.local_stats
        parts = [f"session {self.session_id}", f"device {self.device_state}"]
        if st is not None:
            parts += [f"{st.samples['upper_arm']:,d} + {st.samples['forearm']:,d} samples",
                      f"{st.n_malformed} malformed", f"{sum(st.lost_samples.values())} lost"]
        if self.outbox is not None:
            parts.append(f"stored {self.outbox.acked / 1e6:.2f} MB")
            if self.outbox.unacked_bytes > 4 * self.s.frame_bytes:
                parts.append(f"{self.outbox.unacked_bytes / 1e3:,.0f} kB to send")
        parts.append(f"{self.n_throws} throw{'' if self.n_throws == 1 else 's'}")
        if self.server_state != "connected":
            parts.append(f"server {self.server_state}")
        return " · ".join(parts)

    async def _status_loop(self) -> None:
        import asyncio

        while True:
            self.con.status(self.status_text())
            await asyncio.sleep(self.s.status_every_s)

    async def _stopper(self, client, serial_stop, thread) -> None:
        """On SIGINT/SIGTERM: stop the serial source, let the rest reach the server, then finish."""
        import asyncio

        await self._stopping.wait()
        serial_stop.set()
        await asyncio.get_running_loop().run_in_executor(None, thread.join, 5.0)
        await asyncio.sleep(0.01)  # the thread's last hand-overs (a cut-off line, "stopped") run first
        self._input_closed = True
        self._wake.set()
        if self.outbox.acked >= self.outbox.end:
            self._drained.set()
        deadline = time.monotonic() + self.s.drain_timeout_s
        while not self._drained.is_set() and not self._finished.is_set() and time.monotonic() < deadline:
            try:  # stats messages acknowledge; asking works too when they have stopped coming
                await asyncio.wait_for(self._drained.wait(), 0.5)
            except asyncio.TimeoutError:
                if self.server_state == "connected" and not self.outbox.has_unsent():
                    try:
                        live = await self._http(client, "GET", f"/live/{self.session_id}")
                        self._ack(int(live["stats"]["received_bytes"]))
                    except (ConnectionError, Refused, KeyError, TypeError, ValueError):
                        pass
        self._finished.set()

    async def run(self) -> int:
        import asyncio
        import signal
        import threading

        import httpx

        loop = asyncio.get_running_loop()
        self._stopping, self._finished, self._drained, self._wake = (asyncio.Event() for _ in range(4))
        signals = 0

        def on_signal() -> None:
            nonlocal signals
            signals += 1
            if signals == 1:
                self.con.err("stopping: sending the rest to the server (Ctrl+C again to quit at once)")
                self._stopping.set()
            else:
                self._stop_with("interrupted before the server had stored everything", 1, no_end=True)

        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, on_signal)
        headers = {"Authorization": f"Bearer {self.s.token}"}
        async with httpx.AsyncClient(base_url=self.s.server + API, headers=headers, timeout=30.0) as client:
            try:
                live = await self._open_session(client)
            except (Refused, ConnectionError) as exc:
                return _fail(str(exc))
            session = live["session"]
            self.session_id = session["id"]
            dashboard = f"{self.s.server}/#/sessions/{self.session_id}"
            self.con.err(f"live session {self.session_id} {'resumed' if self.s.resume else 'created'} for "
                         f"{session.get('athlete_name', 'athlete')} (athlete {session['athlete_id']}); watch it "
                         f"at {self.s.server}/#/live/{self.session_id}")
            try:
                ws, received = await self._first_connection()
            except Refused as exc:
                if self.s.resume is None:
                    print(f"session {self.session_id} stays live; resume it with --resume {self.session_id}")
                return _fail(str(exc))
            if ws is None:  # stopped by the user before the stream opened
                print(f"session {self.session_id} stays live; resume it with --resume {self.session_id}")
                return 1
            self.server_state = "connected"
            if self.s.save_dir is not None:
                try:
                    self._copy = await self._open_copy(client, live)
                except (Refused, ConnectionError, OSError) as exc:
                    await ws.close()
                    print(f"session {self.session_id} stays live; resume it with --resume {self.session_id}")
                    return _fail(f"--save {self.s.save_dir}: {exc}")
            self.outbox = Outbox(received, read_back=None if self._copy is None else self._copy.read,
                                 max_memory_bytes=self.s.max_memory_bytes)
            if self.s.resume is not None:  # a line the previous stream left unfinished is cut off here
                self._add_disconnected("throwlab stream resumes the session")
                self._wake.set()
            serial_stop = threading.Event()
            thread = threading.Thread(target=self._serial_thread, args=(loop, serial_stop), daemon=True,
                                      name="serial")
            thread.start()
            tasks = [asyncio.ensure_future(self._stopper(client, serial_stop, thread))]
            if self.con.status_enabled:
                tasks.append(asyncio.ensure_future(self._status_loop()))
            try:
                await self._connections(client, ws)
            finally:
                serial_stop.set()
                if self._catch_up is not None:
                    tasks.append(self._catch_up)
                for t in tasks:
                    t.cancel()
                await asyncio.gather(*tasks, return_exceptions=True)
                await loop.run_in_executor(None, thread.join, 5.0)
                self.con.close()
            return await self._finish(client, dashboard)

    async def _first_connection(self):
        """The first websocket, tried until it opens, the server refuses (raises Refused) or the user stops."""
        import asyncio

        wait = self.s.backoff_s[0]
        while not self._stopping.is_set():
            try:
                return await self._connect()
            except _Retry as exc:
                if exc.busy:
                    raise Refused(str(exc)) from exc
                self.con.err(f"cannot open the stream yet ({exc}); retrying in {wait:.1f} s")
            try:
                await asyncio.wait_for(self._stopping.wait(), wait)
            except asyncio.TimeoutError:
                pass
            wait = min(2 * wait, self.s.backoff_s[1])
        return None, 0

    async def _connections(self, client, ws) -> None:
        """Serve connections until finished; reconnect with backoff after each break."""
        import asyncio

        wait, last_retry = self.s.backoff_s[0], ""
        while True:
            if ws is not None:
                why = await self._serve(ws)
                ws = None
                if self._finished.is_set():
                    return
                self.server_state = "reconnecting"
                self.con.err(f"server connection lost ({why}); reconnecting")
            try:
                await asyncio.wait_for(self._finished.wait(), wait)
                return
            except asyncio.TimeoutError:
                pass
            try:
                ws, received = await self._connect()
            except Refused as exc:
                self._stop_with(str(exc), exc.exit_code, no_end=True)
                return
            except _Retry as exc:
                wait = min(2 * wait, self.s.backoff_s[1])
                self.server_state = f"unreachable ({exc}); next try in {wait:.1f} s"
                if str(exc) != last_retry:  # each new reason once, not every attempt
                    last_retry = str(exc)
                    self.con.err(f"cannot reconnect yet: {exc}; trying again with backoff up to "
                                 f"{self.s.backoff_s[1]:g} s")
                continue
            wait, last_retry = self.s.backoff_s[0], ""
            resend = self.outbox.rewind(received)
            self._report_warnings()
            self.server_state = "connected"
            self.con.err(f"server connection restored: it holds {received:,d} bytes of the stream; sending the "
                         f"{resend:,d} it has not stored")
            self._wake.set()
            if self._input_closed and self.outbox.acked >= self.outbox.end:
                self._drained.set()
            # throws the server stored while this client was away (e.g. while it re-read the stream)
            self._catch_up = asyncio.ensure_future(self._catch_up_throws(client))

    async def _finish(self, client, dashboard: str) -> int:
        st = self.local_stats
        if st is not None:
            bad = ", ".join(f"{k} {v}" for k, v in st.malformed.items() if v) or "none"
            self.con.err(f"device stream: {st.lines:,d} lines, {st.samples['upper_arm']:,d} upper-arm and "
                         f"{st.samples['forearm']:,d} forearm samples, malformed lines: {bad}; lost samples "
                         f"{sum(st.lost_samples.values())}")
        code = 0
        if self._fatal is not None:
            self.con.err(f"throwlab: error: {self._fatal}")
            code = self._fatal_code
        left = self.outbox.unacked_bytes
        if self._copy is not None:
            self._copy.close()
        if left:
            self.con.err(f"throwlab: error: the server has not stored the last {left:,d} bytes of the stream")
            if self._copy is not None and self._copy.failed is None:
                self.con.err(f"throwlab: every byte is in the local copy {self._copy.folder}/: analyse it with "
                             f"`throwlab analyze {self._copy.folder}` or upload its files "
                             f"({', '.join(self._copy.files)}) for the athlete")
            code = code or 1
        if self._ended_job is not None:
            self.con.out(f"session {self.session_id} ended; analysis job {self._ended_job}")
        elif self.s.end and not self._no_end:
            try:
                res = await self._http(client, "POST", f"/live/{self.session_id}/end", timeout=15.0)
                job = res.get("job") or {}
                self._ended_job = job.get("id")
                self.con.out(f"session {self.session_id} ended; analysis job {job.get('id')} "
                             f"({job.get('status', 'queued')}): {self.s.server}{API}/jobs/{job.get('id')}")
            except (ConnectionError, Refused) as exc:
                self.con.err(f"throwlab: error: could not end session {self.session_id}: {exc}")
                self.con.out(f"session {self.session_id} stays live; end it with POST {API}/live/"
                             f"{self.session_id}/end or resume with --resume {self.session_id}")
                code = code or 1
        else:
            self.con.out(f"session {self.session_id} stays live; resume it with --resume {self.session_id}")
        self.con.out(f"session {self.session_id}: {self.n_throws} throw(s) while streaming; "
                     f"dashboard {dashboard}")
        return code


# ------------------------------------------------------------------------------------------------ command


def cmd_stream(args: argparse.Namespace) -> int:
    from urllib.parse import urlsplit

    token = args.token or os.environ.get("THROWLAB_TOKEN", "")
    if not token.strip():
        return _fail(f"no token: pass --token or set THROWLAB_TOKEN (make one with POST {API}/auth/tokens; see "
                     "throwlab stream --help)")
    server = args.server.rstrip("/")
    parts = urlsplit(server)
    if parts.scheme not in ("http", "https") or not parts.netloc or parts.path not in ("", "/"):
        return _fail(f"--server {args.server!r}: give the server's base URL, e.g. http://127.0.0.1:8000")
    if args.baud <= 0:
        return _fail(f"--baud {args.baud}: choose a positive baud rate, e.g. 921600")
    if args.ball_mass is not None and not 0 <= args.ball_mass <= 1:
        return _fail(f"--ball-mass {args.ball_mass:g}: choose a mass from 0 to 1 kg")
    if args.resume is not None and (args.athlete is not None or args.setup is not None
                                    or args.ball_mass is not None):
        return _fail("--resume continues an existing session: leave out --athlete, --setup and --ball-mass")
    if args.save is not None:  # checked before a session is created
        folder = os.path.abspath(args.save)
        if os.path.exists(folder) and not os.path.isdir(folder):
            return _fail(f"--save {args.save}: not a folder")
        try:
            os.makedirs(folder, exist_ok=True)
        except OSError as exc:
            return _fail(f"--save {args.save}: cannot create the folder ({exc.strerror})")
        if not os.access(folder, os.W_OK | os.X_OK):
            return _fail(f"--save {args.save}: this user may not write there")
        if args.resume is None and os.path.exists(os.path.join(folder, LocalCopy.STREAM)):
            return _fail(f"--save {args.save}: it already holds a {LocalCopy.STREAM} (of another session?); choose "
                         f"a new folder, or continue that session with --resume ID")
    try:  # a bad URL or baud rate fails here; a device that is not plugged in yet is waited for
        import serial

        serial.serial_for_url(args.serial, baudrate=args.baud, do_not_open=True)
    except (ValueError, serial.SerialException) as exc:
        return _fail(f"--serial {args.serial!r}: {exc}")
    settings = StreamSettings(port=args.serial, server=server, token=token.strip(), baudrate=args.baud,
                              athlete_id=args.athlete, setup_id=args.setup, ball_mass_kg=args.ball_mass,
                              resume=args.resume, end=not args.no_end, save_dir=args.save)
    import asyncio

    console = Console(sys.stderr.isatty())
    try:
        return asyncio.run(Streamer(settings, console).run())
    finally:
        console.close()


def add_stream_parser(subparsers) -> None:
    """Register ``stream`` on the ``throwlab`` command's subparsers."""
    s = subparsers.add_parser(
        "stream", help="stream the sensors' serial receiver to a server's live session",
        description="Stream your IMUs live: forward a serial receiver's protocol lines to a throwlab server, "
        "see each throw as it is analysed, end the session (full analysis) with Ctrl+C.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("--serial", required=True, metavar="PORT",
                   help="the receiver's serial port: /dev/ttyUSB0, /dev/ttyACM0, /dev/serial/by-id/..., COM3, or "
                   "a pyserial URL (socket://host:port)")
    s.add_argument("--baud", type=int, default=921600, help="baud rate of a UART (USB CDC ignores it; default 921600)")
    s.add_argument("--athlete", type=int, default=None, metavar="ID",
                   help="the athlete who throws (required, except for a player streaming their own throws)")
    s.add_argument("--server", default="http://127.0.0.1:8000", metavar="URL",
                   help="the throwlab server (default http://127.0.0.1:8000)")
    s.add_argument("--token", default=None, metavar="T",
                   help="bearer token (default: $THROWLAB_TOKEN); made with POST /api/v1/auth/tokens")
    s.add_argument("--setup", type=int, default=None, metavar="ID",
                   help="the sensor setup (its alignment is reused when the session has no alignment trial)")
    s.add_argument("--ball-mass", type=float, default=None, metavar="KG",
                   help="mass of the ball held until release, 0 for none (default: the server's, a baseball, "
                   "0.145)")
    s.add_argument("--resume", type=int, default=None, metavar="SESSION_ID",
                   help="continue a live session (after --no-end, a crash, or from another machine)")
    s.add_argument("--save", default=None, metavar="DIR",
                   help="also keep the stream on this machine, as a session bundle in DIR (live_stream.txt + "
                   "session.json; throwlab analyze DIR reads it)")
    s.add_argument("--no-end", action="store_true",
                   help="on Ctrl+C leave the session live (resume it later) instead of ending it")
    s.set_defaults(func=cmd_stream)
