"""A serial port as a live source: read, parse, call back; survive unplugging and reconnect.

The port is opened with ``serial.serial_for_url``, so a device path (``/dev/ttyACM0``, a pty, a symlink), or a
pyserial URL (``loop://``, ``socket://host:port``) both work. One thread runs :meth:`SerialSource.run`; it
owns the port and the :class:`~throwlab.live.protocol.LineParser`. Another thread stops it with the event.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Callable

import serial

from throwlab.live.protocol import TRUNCATED_BY_DISCONNECT, LineParser, ParsedBatch, ParseStats

CONNECTED = "connected"
RECONNECTING = "reconnecting"
#: Prefix of the "disconnected: <reason>" status.
DISCONNECTED = "disconnected"
_MAX_READ_BYTES = 1 << 20
_GATHER_BYTES = 16384
_GATHER_S = 0.005


class SerialSource:
    """Lines of the live protocol from a serial port.

    Args:
        port: device path or pyserial URL. A path is also watched: if it disappears while the port is open
            (the device was unplugged), the port is closed even if reads do not fail.
        baudrate: for real UARTs (USB CDC devices ignore it). At 921600 baud (~92 kB/s) a 12-field line of
            ~100 bytes allows ~900 lines/s; 2 sensors × 2 kHz need USB CDC or a faster link.
        reconnect_s: wait between attempts to (re)open the port, s.
        read_timeout_s: longest a read blocks, s; also the longest :meth:`run` takes to notice ``stop``.

    Attributes:
        parser: the stream's parser. Its state spans reconnects: a reconnected device is taken as the same
            stream (sequence gaps over the disconnect count as lost samples), unless its clock started again
            (a restarted device; see :meth:`LineParser.flush`).
    """

    def __init__(self, port: str, baudrate: int = 921600, reconnect_s: float = 0.5,
                 read_timeout_s: float = 0.1) -> None:
        self.port = port
        self.baudrate = baudrate
        self.reconnect_s = reconnect_s
        self.read_timeout_s = read_timeout_s
        self.parser = LineParser()

    @property
    def stats(self) -> ParseStats:
        """The running parse counts (a snapshot; may be read from any thread while :meth:`run` runs)."""
        return self.parser.stats

    def run(self, on_batch: Callable[[ParsedBatch], None], stop: threading.Event,
            on_status: Callable[[str], None] | None = None) -> None:
        """Read until ``stop`` is set, reconnecting as needed. Blocks; run it in its own thread.

        Args:
            on_batch: called (in this thread) with every batch that consumed bytes or rejected a line; the
                batches' ``raw`` joined is every byte received. An exception in it propagates out of ``run``
                (after the port is closed).
            stop: set from any thread to end ``run`` within about ``read_timeout_s`` (or at once while
                waiting to reconnect).
            on_status: optional, called with ``"connected"`` when the port opens, ``"disconnected: <reason>"``
                when it closes (or could not be opened; ``"disconnected: stopped"`` at the end) and
                ``"reconnecting"`` once per outage while it retries every ``reconnect_s``. A partial line
                at a disconnect is dropped as ``truncated_by_disconnect`` and delivered to ``on_batch``
                before the status.

        Raises:
            ValueError: invalid port settings (e.g. a bad URL or baud rate); never for a missing device.
        """
        def on_data(data: bytes) -> None:
            batch = self.parser.feed(data)
            if batch.raw or batch.malformed:
                on_batch(batch)

        def on_gone() -> None:
            dropped = self.parser.flush(TRUNCATED_BY_DISCONNECT)
            if dropped.raw or dropped.malformed:
                on_batch(dropped)

        self._loop(on_data, on_gone, stop, on_status)

    def run_raw(self, on_bytes: Callable[[bytes], None], stop: threading.Event,
                on_status: Callable[[str], None] | None = None) -> None:
        """As :meth:`run`, but nothing is parsed: ``on_bytes`` gets every chunk as read (a partial line
        too), so a caller can store the bytes before its own parser sees them; a disconnect is told only by
        ``on_status`` (the caller decides what a cut-off line becomes). :attr:`parser` stays unused."""
        self._loop(on_bytes, lambda: None, stop, on_status)

    def _loop(self, on_data: Callable[[bytes], None], on_gone: Callable[[], None], stop: threading.Event,
              on_status: Callable[[str], None] | None) -> None:
        status = on_status if on_status is not None else (lambda _s: None)
        outage_reported = False
        while not stop.is_set():
            try:
                port = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=self.read_timeout_s)
            except serial.SerialException as exc:  # also OSError: no such device, permission, busy
                if not outage_reported:
                    status(f"{DISCONNECTED}: {exc}")
                    status(RECONNECTING)
                    outage_reported = True
                stop.wait(self.reconnect_s)
                continue
            outage_reported = False
            try:
                status(CONNECTED)
                reason = self._read_until_gone(port, on_data, stop)
            finally:
                port.close()
            on_gone()
            status(f"{DISCONNECTED}: {reason}")
            if not stop.is_set():
                status(RECONNECTING)
                outage_reported = True
                stop.wait(self.reconnect_s)

    def _read_until_gone(self, port: serial.SerialBase, on_data: Callable[[bytes], None],
                         stop: threading.Event) -> str:
        """Read until ``stop`` (returns ``"stopped"``) or the device goes (returns why)."""
        watch_path = "://" not in self.port
        while not stop.is_set():
            try:
                data = self._read_available(port)
            except (serial.SerialException, OSError) as exc:
                return str(exc) or type(exc).__name__
            if not data:
                if watch_path and not os.path.exists(self.port):
                    return f"the device path {self.port} has disappeared"
                continue
            on_data(data)
        return "stopped"

    @staticmethod
    def _read_available(port: serial.SerialBase) -> bytes:
        """What is waiting, else block up to the read timeout for the first byte and take what followed.

        A small read waits ``_GATHER_S`` for more, so the parser runs on a few ms of data at a time rather
        than on every USB packet (its cost per call is ~0.1 ms whatever the size).
        """
        waiting = port.in_waiting
        data = port.read(min(waiting, _MAX_READ_BYTES) if waiting else 1)
        if data and len(data) < _GATHER_BYTES:
            time.sleep(_GATHER_S)
            try:
                more = port.in_waiting
                if more:
                    data += port.read(min(more, _MAX_READ_BYTES))
            except (serial.SerialException, OSError):
                pass  # the device went while gathering: deliver what was read; the next read reports it
        return data
