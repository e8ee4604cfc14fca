"""Zip bombs for the tests of issue 12, item 1 (tests/formats/ and tests/server/test_security_zip_bomb.py)."""

from __future__ import annotations

import struct
import zipfile
from pathlib import Path

MiB = 1024 * 1024
HEADER = (b"Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),"
          b"Accelerometer Y (g),Accelerometer Z (g),Magnetometer X (uT),Magnetometer Y (uT),Magnetometer Z (uT)\n")
ROW0 = b"0,0,0,0,0,0,1,20,0,40\n"


def write_bomb(path: Path, mib: int, line: bytes = b"0\n", member: str = "upper_arm.csv") -> Path:
    """A bundle zip whose ``member`` is the header, one valid row, then ``mib`` MiB of ``line`` (so line 3 is
    the first bad one); the other sensor file is valid. ~1 MB per 1 GiB unpacked."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        with zf.open(member, "w", force_zip64=True) as f:
            f.write(HEADER + ROW0)
            block = line * (MiB // len(line))
            for _ in range(mib):
                f.write(block)
        other = "forearm.csv" if member == "upper_arm.csv" else "upper_arm.csv"
        zf.writestr(other, HEADER + ROW0 + b"0.001,0,0,0,0,0,1,20,0,40\n")
    return path


def set_declared_size(path: Path, member: str, size: int) -> None:
    """Overwrite the uncompressed size the zip's central directory declares for ``member`` (a 32-bit field)."""
    raw = bytearray(path.read_bytes())
    at = 0
    while True:
        at = raw.index(b"PK\x01\x02", at)
        name_len = struct.unpack("<H", raw[at + 28:at + 30])[0]
        if raw[at + 46:at + 46 + name_len].decode() == member:
            break
        at += 4
    struct.pack_into("<I", raw, at + 24, size)
    path.write_bytes(bytes(raw))
