"""Live sessions without a server: the IMUs' line protocol (``docs/live_protocol.md``), a serial-port source,
pairing the two sensors' samples, and the online analysis.

``protocol``, ``assemble`` and ``session`` are pure (bytes in, arrays in SI units and throws out);
``serial_source`` does the I/O (pyserial) and reconnects when the device is unplugged. The server's runtime
for live streams (storage, events, sources) is :mod:`throwlab.api.live_hub`; nothing here imports the server.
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
