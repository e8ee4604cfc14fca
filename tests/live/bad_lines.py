"""One malformed protocol line per reason the parser reports (docs/live_protocol.md), shared by the tests that
mix garbage into a stream (tests/live, tests/server)."""

from __future__ import annotations

#: reason → a line the parser rejects for it
BAD_LINES: dict[str, bytes] = {
    "field_count": b"upper_arm,1,0.5,1,2\n",
    "unknown_sensor": b"wrist,,0.5,1,2,3,4,5,6\n",
    "not_a_number": b"forearm,,0.5,1,2,three,4,5,6\n",
    "not_finite": b"FA,,0.5,nan,2,3,4,5,6\n",
    "bad_seq": b"UA,-4,0.5,1,2,3,4,5,6\n",
    "time_backwards": b"upper_arm,,0.0,1,2,3,4,5,6,7,8,9\n",
    "too_long": b"forearm," + b"1" * 1100 + b"\n",
    "binary": b"\x00\xff\xfe\x13\x80,\x01\n",
}
