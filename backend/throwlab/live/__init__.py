"""Live sessions: the IMUs' line protocol (``docs/live_protocol.md``) and a serial-port source.

``protocol`` is pure (bytes in, arrays in SI units out); ``serial_source`` does the I/O (pyserial) and
reconnects when the device is unplugged.
"""

from throwlab.live.protocol import (
    DEVICE_MARKER,
    REASONS,
    SENSORS,
    LineParser,
    MalformedLine,
    ParsedBatch,
    ParseStats,
    SensorSamples,
    format_line,
    format_lines,
    recording_to_lines,
    stream_batches,
)
from throwlab.live.serial_source import SerialSource

__all__ = [
    "DEVICE_MARKER",
    "REASONS",
    "SENSORS",
    "LineParser",
    "MalformedLine",
    "ParseStats",
    "ParsedBatch",
    "SensorSamples",
    "SerialSource",
    "format_line",
    "format_lines",
    "recording_to_lines",
    "stream_batches",
]
