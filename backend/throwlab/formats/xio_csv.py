"""x-io Technologies sensor CSV: reader and writer.

The format (x-io Fusion / NGIMU exports, sample in ``shared/data/formats/xio_fusion``): one header line, then
one comma-separated row per sample::

    Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),
    Accelerometer Y (g),Accelerometer Z (g),Magnetometer X (uT),Magnetometer Y (uT),Magnetometer Z (uT)

(one line in the file), or the same without the three magnetometer columns. Units are converted on reading:
deg/s → rad/s, g → m/s² (``STANDARD_GRAVITY_MPS2``), µT stays µT.

Reading streams: the content is taken in pieces of about :data:`CHUNK_BYTES` (from a file, a zip member as it
is unpacked, or bytes in memory), and each block of whole lines is converted at once by numpy's C reader
(``np.loadtxt``). Only when that fails, or its result has a value outside :data:`PLAUSIBLE_ABS` (NaN
included), a time out of order or too close to the previous one (:data:`MIN_SAMPLE_INTERVAL_S`) or a missing
row, does a per-line Python pass run over that block, which is the single authority on what is valid and
produces the error message, naming the file, line and column. Reading stops at the first bad line, so the
memory a file needs beyond its samples is a few blocks, whatever follows the problem; a line longer than
:data:`MAX_LINE_BYTES` is refused without reading on.
"""

from __future__ import annotations

import io
import math
import os
import re
from difflib import get_close_matches
from typing import BinaryIO, Iterable, Iterator, Sequence

import numpy as np

from throwlab.formats.errors import InputError
from throwlab.motion.recording import STANDARD_GRAVITY_MPS2, ImuRecording

TIME_COLUMN = "Time (s)"
GYRO_COLUMNS = ("Gyroscope X (deg/s)", "Gyroscope Y (deg/s)", "Gyroscope Z (deg/s)")
ACCEL_COLUMNS = ("Accelerometer X (g)", "Accelerometer Y (g)", "Accelerometer Z (g)")
MAG_COLUMNS = ("Magnetometer X (uT)", "Magnetometer Y (uT)", "Magnetometer Z (uT)")
#: The header without magnetometer (7 columns) and with it (10 columns).
XIO_COLUMNS_NO_MAG: tuple[str, ...] = (TIME_COLUMN, *GYRO_COLUMNS, *ACCEL_COLUMNS)
XIO_COLUMNS: tuple[str, ...] = (*XIO_COLUMNS_NO_MAG, *MAG_COLUMNS)

#: Largest accepted magnitude per quantity, in file units (inclusive). Far beyond what any IMU measures
#: (gyroscopes reach ±2000–4000 °/s, accelerometers ±16–400 g, magnetometers ±5000 µT; a pitcher's arm turns
#: at up to ~10 000 °/s), yet small enough that the analysis' arithmetic cannot overflow: a larger value is a
#: corrupt file, and it is refused naming its line and column.
MAX_ABS_TIME_S = 1e10
MAX_ABS_GYRO_DPS = 1e5
MAX_ABS_ACC_G = 1e4
MAX_ABS_MAG_UT = 1e5
#: The same per column of :data:`XIO_COLUMNS`: (limit, unit for messages).
PLAUSIBLE_ABS: dict[str, tuple[float, str]] = {
    TIME_COLUMN: (MAX_ABS_TIME_S, "s"),
    **{c: (MAX_ABS_GYRO_DPS, "deg/s") for c in GYRO_COLUMNS},
    **{c: (MAX_ABS_ACC_G, "g") for c in ACCEL_COLUMNS},
    **{c: (MAX_ABS_MAG_UT, "uT") for c in MAG_COLUMNS},
}
#: The shortest accepted time between two rows, s: 1 µs, a sample rate of 1 MHz — far above any IMU's, and the
#: clock's own tolerance for "the same instant". Closer rows (e.g. 1e-300 s apart) are refused naming the line.
MIN_SAMPLE_INTERVAL_S = 1e-6
#: Bytes taken from the source at a time (the fast path converts one block of whole lines per call).
CHUNK_BYTES = 1 << 20
#: The longest accepted line, bytes (a real row is < 200); a longer one is refused as soon as it is seen.
MAX_LINE_BYTES = 4096

_DEG2RAD = np.pi / 180.0
_UTF8_BOM = b"\xef\xbb\xbf"
_WRITE_BLOCK_ROWS = 20_000
_BLANK = b" \t\n"


# ----------------------------------------------------------------------------------------------- reading


def read_xio_csv(source: str | os.PathLike | bytes, name: str | None = None,
                 max_samples: int | None = None) -> ImuRecording:
    """Read one x-io sensor CSV file.

    Args:
        source: a path to the file, or the file's content as bytes.
        name: the file name used in error messages; default the path's basename (``"<bytes>"`` for bytes).
        max_samples: refuse a file with more rows than this (None: no limit).

    Returns:
        ImuRecording with ``t_s`` (N,) s, ``gyr_rps`` (N, 3) rad/s, ``acc_mps2`` (N, 3) m/s² and ``mag_ut``
        (N, 3) µT or None when the file has no magnetometer columns; all float64, freshly allocated.

    Raises:
        InputError: the file is missing, empty, has no samples, a wrong header (missing, unknown, extra or
            reordered column, wrong unit), a line longer than :data:`MAX_LINE_BYTES`, a row with the wrong
            number of values, a cell that is not a finite number or lies outside :data:`PLAUSIBLE_ABS`, times
            that are not strictly increasing or closer than :data:`MIN_SAMPLE_INTERVAL_S`, or more rows than
            ``max_samples``. The error names file, line and column.

    Tolerated: a UTF-8 byte-order mark, CRLF (or CR) line ends, spaces/tabs around cells, blank lines at the
    end of the file.
    """
    if isinstance(source, (bytes, bytearray, memoryview)):
        return read_xio_chunks(_memory_chunks(source), name if name is not None else "<bytes>", max_samples)
    file = name if name is not None else os.path.basename(os.fspath(source))
    try:
        fh = open(source, "rb")
    except FileNotFoundError:
        raise InputError(file, f"file not found: {os.fspath(source)}") from None
    except IsADirectoryError:
        raise InputError(file, f"is a folder, not a CSV file: {os.fspath(source)}") from None
    except OSError as exc:
        raise InputError(file, f"cannot be read: {exc.strerror or exc}") from None
    with fh:
        return read_xio_chunks(file_chunks(fh, file), file, max_samples)


def read_xio_chunks(chunks: Iterable[bytes], file: str, max_samples: int | None = None) -> ImuRecording:
    """Read x-io CSV content given in pieces of any size (e.g. a zip member as it is unpacked).

    Each piece is parsed as it arrives and no more pieces are taken after the first bad line, so a huge or
    endless source costs the memory of its valid rows plus a few blocks. Same result, rules and errors as
    :func:`read_xio_csv` (``file`` names the content in messages).
    """
    return _to_recording(_parse_chunks(chunks, file, max_samples))


def file_chunks(fh: BinaryIO, file: str, size: int = CHUNK_BYTES) -> Iterator[bytes]:
    """The content of an open binary file in pieces of ``size`` bytes (an OSError becomes an InputError)."""
    while True:
        try:
            chunk = fh.read(size)
        except OSError as exc:
            raise InputError(file, f"cannot be read: {exc.strerror or exc}") from None
        if not chunk:
            return
        yield chunk


def _memory_chunks(data: bytes | bytearray | memoryview, size: int = CHUNK_BYTES) -> Iterator[bytes]:
    view = memoryview(data).cast("B")
    for i in range(0, len(view), size):
        yield bytes(view[i:i + size])


def _line_blocks(chunks: Iterable[bytes], file: str) -> Iterator[tuple[int, bytes]]:
    """``(line number of its first line, block)``: the content as blocks of whole lines with ``\\n`` line ends
    (CR and CRLF converted); each block ends with ``\\n`` except perhaps the last one.

    Raises InputError for a line longer than :data:`MAX_LINE_BYTES` as soon as that many bytes of it are seen.
    """
    line_no = 1
    carry = b""
    for chunk in chunks:
        if not chunk:
            continue
        data = carry + chunk if carry else bytes(chunk)
        # a CR at the very end may be the first half of a CRLF: it stays for the next piece
        work_end = len(data) - 1 if data.endswith(b"\r") else len(data)
        k = max(data.rfind(b"\n", 0, work_end), data.rfind(b"\r", 0, work_end))
        if k < 0:
            carry = data
        else:
            block, carry = data[:k + 1], data[k + 1:]
            if b"\r" in block:
                block = block.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
            yield line_no, block
            line_no += block.count(b"\n")
        if len(carry) > MAX_LINE_BYTES:
            what = "the header line" if line_no == 1 else "a row"
            raise InputError(file, f"line {line_no} is longer than {MAX_LINE_BYTES} bytes ({what} of an x-io CSV "
                                   f"is < 300 bytes): not an x-io sensor file, or its line ends are missing",
                             line=line_no)
    if carry:
        yield line_no, carry.replace(b"\r\n", b"\n").replace(b"\r", b"\n")


def _parse_chunks(chunks: Iterable[bytes], file: str, max_samples: int | None) -> "_Rows":
    """Header check, then every data row (see :class:`_Rows`); the work of :func:`read_xio_chunks`."""
    blocks = _line_blocks(chunks, file)
    _, first = next(blocks, (1, b""))
    if first.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise InputError(file, "the file is UTF-16 text; save it as plain CSV (UTF-8)", line=1)
    if first.startswith(_UTF8_BOM):
        first = first[len(_UTF8_BOM):]
    k = first.find(b"\n")
    header_bytes, rest = (first, b"") if k < 0 else (first[:k], first[k + 1:])
    header = header_bytes.decode("utf-8", "replace")
    if not header.strip() and not rest.strip(_BLANK) and all(not b.strip(_BLANK) for _, b in blocks):
        raise InputError(file, "the file is empty; expected the x-io header line and one row per sample")
    rows = _Rows(_check_header(header, file), file, max_samples)
    rows.feed(2, rest)
    for line_no, block in blocks:
        rows.feed(line_no, block)
    if not rows.n:
        raise InputError(file, "no samples: the file has the header line but no data rows")
    return rows


class _Rows:
    """The data rows of one file, fed as blocks of whole lines (in file units and column order).

    A block's fast path is numpy's C reader plus vectorised checks; the careful path (:func:`_slow_parse`)
    runs only on a block where those fail and raises at its first problem. Blank lines are fine only at the
    end of the file: one followed by more rows is refused (``blank_at`` remembers it across blocks).
    """

    def __init__(self, columns: Sequence[str], file: str, max_samples: int | None) -> None:
        self.columns = tuple(columns)
        self.file = file
        self.max_samples = max_samples
        self.limits = np.array([PLAUSIBLE_ABS[c][0] for c in self.columns])
        self.parts: list[np.ndarray] = []
        self.n = 0
        self.prev: tuple[float, int, str] | None = None   # the last row's time, line and time text
        self.blank_at: int | None = None

    def feed(self, line_no: int, block: bytes) -> None:
        body = block.rstrip(_BLANK)
        if not body:
            if block and self.blank_at is None:
                self.blank_at = line_no
            return
        if self.blank_at is not None:
            raise InputError(self.file, f"empty line; expected {len(self.columns)} values separated by commas",
                             line=self.blank_at)
        n_lines = body.count(b"\n") + 1
        if self.max_samples is not None and self.n + n_lines > self.max_samples:
            keep = self.max_samples - self.n
            if keep > 0:  # a problem in the rows before the limit is the first one
                cut = -1
                for _ in range(keep):
                    cut = body.index(b"\n", cut + 1)
                self._add(body[:cut], line_no, keep)
            raise InputError(self.file, f"more than {self.max_samples} samples; split the session into shorter "
                                        f"recordings", line=self.max_samples + 2)
        self._add(body, line_no, n_lines)
        if block.count(b"\n", len(body)) > 1:  # blank lines after the block's last row
            self.blank_at = line_no + n_lines

    def _add(self, body: bytes, line_no: int, n_lines: int) -> None:
        parsed = self._fast(body, n_lines)
        if parsed is None:  # the authority: raises at the block's first problem
            parsed = _slow_parse(body, line_no, self.columns, self.file, self.prev)
        last = body[body.rfind(b"\n") + 1:]
        self.prev = (float(parsed[-1, 0]), line_no + n_lines - 1,
                     last.split(b",", 1)[0].strip().decode("utf-8", "replace"))
        self.parts.append(parsed)
        self.n += n_lines

    def _fast(self, body: bytes, n_lines: int) -> np.ndarray | None:
        try:
            parsed = np.loadtxt(io.BytesIO(body), delimiter=",", comments=None, dtype=np.float64, ndmin=2)
        except ValueError:
            return None
        if parsed.shape != (n_lines, len(self.columns)):
            return None
        in_range = (np.abs(parsed) <= self.limits).all()   # NaN fails too
        t = parsed[:, 0]
        spaced = bool((t[1:] - t[:-1] >= MIN_SAMPLE_INTERVAL_S).all())
        if self.prev is not None:
            spaced = spaced and t[0] - self.prev[0] >= MIN_SAMPLE_INTERVAL_S
        return parsed if in_range and spaced else None


def _to_recording(rows: _Rows) -> ImuRecording:
    """The rows (file units) → ImuRecording in SI units: new arrays, each block freed once it is copied."""
    n, parts = rows.n, rows.parts
    t_s, gyr_rps, acc_mps2 = np.empty(n), np.empty((n, 3)), np.empty((n, 3))
    mag_ut = np.empty((n, 3)) if len(rows.columns) == 10 else None
    a = 0
    parts.reverse()
    while parts:
        p = parts.pop()
        b = a + p.shape[0]
        t_s[a:b] = p[:, 0]
        np.multiply(p[:, 1:4], _DEG2RAD, out=gyr_rps[a:b])
        np.multiply(p[:, 4:7], STANDARD_GRAVITY_MPS2, out=acc_mps2[a:b])
        if mag_ut is not None:
            mag_ut[a:b] = p[:, 7:10]
        a = b
    return ImuRecording(t_s=t_s, gyr_rps=gyr_rps, acc_mps2=acc_mps2, mag_ut=mag_ut)


# ------------------------------------------------------------------------------------------------ header

_HEADER_CELL_RE = re.compile(r"^(?P<quantity>.*?)\s*\((?P<unit>[^()]*)\)\s*$")


def _split_column(cell: str) -> tuple[str, str | None]:
    """``"Gyroscope X (deg/s)"`` → ``("Gyroscope X", "deg/s")``; no unit → ``(cell, None)``."""
    m = _HEADER_CELL_RE.match(cell)
    if m is None:
        return cell.strip(), None
    return m.group("quantity").strip(), m.group("unit").strip()


def _norm(quantity: str) -> str:
    return " ".join(quantity.lower().split())


_EXPECTED_UNIT = {_norm(_split_column(c)[0]): (c, _split_column(c)[1]) for c in XIO_COLUMNS}


def _check_header(header: str, file: str) -> tuple[str, ...]:
    """Validate line 1; return the expected column names (7 or 10). Raises InputError on any mismatch."""
    cells = [c.strip() for c in header.split(",")]
    if tuple(cells) == XIO_COLUMNS:
        return XIO_COLUMNS
    if tuple(cells) == XIO_COLUMNS_NO_MAG:
        return XIO_COLUMNS_NO_MAG
    expected_txt = ",".join(XIO_COLUMNS)
    if not header.strip():
        raise InputError(file, f"line 1 is empty; expected the x-io header: {expected_txt}", line=1)
    if len(cells) == 1 and (";" in header or "\t" in header):
        sep = "semicolons" if ";" in header else "tabs"
        raise InputError(file, f"the columns are separated by {sep}; x-io CSV files use commas", line=1)
    if _looks_numeric(cells[0]):
        raise InputError(file, f"the header line is missing: line 1 holds numbers, expected the column "
                               f"names {expected_txt}", line=1)

    seen: dict[str, int] = {}
    for i, cell in enumerate(cells):
        if not cell:
            raise InputError(file, f"column {i + 1} has no name (an extra comma?); expected header: "
                                   f"{expected_txt}", line=1)
        quantity, unit = _split_column(cell)
        key = _norm(quantity)
        if key not in _EXPECTED_UNIT:
            hint = get_close_matches(cell, XIO_COLUMNS, n=1, cutoff=0.6)
            dym = f' (did you mean "{hint[0]}"?)' if hint else ""
            raise InputError(file, f"unknown column{dym}; x-io columns are: {', '.join(XIO_COLUMNS)}",
                             line=1, field=cell)
        proper, expected_unit = _EXPECTED_UNIT[key]
        if unit is None:
            raise InputError(file, f'no unit given; expected "{proper}" (unit {expected_unit})',
                             line=1, field=cell)
        if unit != expected_unit:
            raise InputError(file, f"the unit is {unit}, expected {expected_unit}", line=1, field=cell)
        if cell != proper:
            raise InputError(file, f'column name must be written exactly "{proper}"', line=1, field=cell)
        if key in seen:
            raise InputError(file, f"column appears twice (columns {seen[key] + 1} and {i + 1})",
                             line=1, field=cell)
        seen[key] = i

    has_any_mag = any(c in cells for c in MAG_COLUMNS)
    required = XIO_COLUMNS if has_any_mag else XIO_COLUMNS_NO_MAG
    missing = [c for c in required if c not in cells]
    if missing:
        if missing[0] in MAG_COLUMNS:
            what = "the magnetometer columns come as all three (X, Y, Z) or none"
        else:
            what = "every x-io file has the time, gyroscope and accelerometer columns"
        raise InputError(file, f"missing column; {what}; expected header: {','.join(required)}",
                         line=1, field=missing[0])
    raise InputError(file, f"the columns are in the wrong order; expected: {','.join(required)}", line=1)


def _looks_numeric(cell: str) -> bool:
    return _NUMBER_RE.fullmatch(cell) is not None


# ---------------------------------------------------------------------------------- careful (slow) path

_NUMBER_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_NON_FINITE_WORDS = {"nan", "inf", "infinity"}


def _slow_parse(body: bytes, first_line: int, columns: Sequence[str], file: str,
                prev: tuple[float, int, str] | None) -> np.ndarray:
    """Parse the rows of ``body`` (``\\n``-separated, the first on file line ``first_line``) one by one; the
    authority on validity.

    ``prev`` is the row before the block (time, line, time text) or None at the start of the file. Lines are
    taken one at a time, so a huge block costs no more than its result. Returns (rows, n_cols) float64 in file
    units; raises InputError at the first problem (row structure, then cells left to right, then the time
    against the previous row).
    """
    n_cols = len(columns)
    n_lines = body.count(b"\n") + 1
    out = np.empty((n_lines, n_cols))
    pos = 0
    for k in range(n_lines):
        end = body.find(b"\n", pos)
        end = len(body) if end < 0 else end
        line = body[pos:end].decode("utf-8", "replace")
        pos = end + 1
        line_no = first_line + k
        if not line.strip():
            raise InputError(file, f"empty line; expected {n_cols} values separated by commas", line=line_no)
        cells = line.split(",")
        if len(cells) != n_cols:
            n = len(cells)
            raise InputError(file, f"this row has {n} value{'s' if n != 1 else ''} but the header has "
                                   f"{n_cols} columns", line=line_no)
        row = out[k]
        for j, raw in enumerate(cells):
            row[j] = _cell_value(raw.strip(), file, line_no, columns[j])
        t, t_text = float(row[0]), cells[0].strip()
        if prev is not None:
            prev_t, prev_line, prev_text = prev
            if t == prev_t:
                raise InputError(file, f"duplicate time {t_text} s: line {prev_line} has the same time; times "
                                       f"must increase from row to row", line=line_no, field=columns[0])
            if t < prev_t:
                raise InputError(file, f"time goes backwards: {t_text} s comes after {prev_text} s on line "
                                       f"{prev_line}", line=line_no, field=columns[0])
            if t - prev_t < MIN_SAMPLE_INTERVAL_S:
                raise InputError(file, f"time {t_text} s is only {t - prev_t:.3g} s after {prev_text} s on line "
                                       f"{prev_line}; rows must be at least {MIN_SAMPLE_INTERVAL_S * 1e6:g} µs "
                                       f"apart (a sample rate of at most 1 MHz)", line=line_no, field=columns[0])
        prev = (t, line_no, t_text)
    return out


def _cell_value(cell: str, file: str, line_no: int, column: str) -> float:
    if not cell:
        raise InputError(file, "empty cell; expected a number", line=line_no, field=column)
    if _NUMBER_RE.fullmatch(cell) is None:
        if cell.lower().lstrip("+-") in _NON_FINITE_WORDS:
            raise InputError(file, f"not a finite number: {cell!r}; every sample needs a real value "
                                   f"(was the sensor disconnected?)", line=line_no, field=column)
        raise InputError(file, f"not a number: {cell!r}", line=line_no, field=column)
    value = float(cell)
    if not math.isfinite(value):
        raise InputError(file, f"not a finite number: {cell!r} (too large)", line=line_no, field=column)
    limit, unit = PLAUSIBLE_ABS[column]
    if abs(value) > limit:
        raise InputError(file, f"{cell} {unit} is outside the plausible range (at most ±{limit:g} {unit}; no sensor "
                               f"measures more): a corrupt file?", line=line_no, field=column)
    return value


# ----------------------------------------------------------------------------------------------- writing


def format_xio_csv(rec: ImuRecording) -> str:
    """The x-io CSV text of a recording (header, then one row per sample, ``\\n`` line ends).

    Args:
        rec: the samples (SI units); ``rec.mag_ut`` None writes the 7-column header.

    Returns:
        The file content. Sensor values are written in file units (deg/s, g, uT) with ``%.9g``, which
        round-trips float32 exactly and float64 to ~1e-9 relative. Times use 7 decimals (0.1 µs, as x-io
        writes them), or 9 or 12 when needed to keep every written time at least
        :data:`MIN_SAMPLE_INTERVAL_S` above the previous one.

    Raises:
        ValueError: what the reader would refuse, so the file could not be read back: non-finite values or
            values outside :data:`PLAUSIBLE_ABS`, times not strictly increasing or closer than
            :data:`MIN_SAMPLE_INTERVAL_S`.
    """
    cols = [rec.t_s[:, None], np.asarray(rec.gyr_rps) / _DEG2RAD,
            np.asarray(rec.acc_mps2) / STANDARD_GRAVITY_MPS2]
    if rec.mag_ut is not None:
        cols.append(np.asarray(rec.mag_ut))
    data = np.hstack(cols).astype(np.float64)
    if not np.isfinite(data).all():
        raise ValueError("cannot write non-finite values (NaN or infinity) to an x-io CSV")
    limits = np.array([PLAUSIBLE_ABS[c][0] for c in (XIO_COLUMNS if rec.mag_ut is not None else XIO_COLUMNS_NO_MAG)])
    if not (np.abs(data) <= limits).all():
        col = int(np.argwhere(~(np.abs(data) <= limits))[0, 1])
        name = (XIO_COLUMNS if rec.mag_ut is not None else XIO_COLUMNS_NO_MAG)[col]
        raise ValueError(f"cannot write {name} values beyond ±{limits[col]:g} (the reader refuses them)")
    t = data[:, 0]
    if t.size > 1 and not (t[1:] > t[:-1]).all():
        raise ValueError("cannot write an x-io CSV whose times are not strictly increasing")
    min_dt_s = float(np.min(np.diff(t))) if t.size > 1 else np.inf
    if min_dt_s < MIN_SAMPLE_INTERVAL_S:
        raise ValueError(f"cannot write rows closer than {MIN_SAMPLE_INTERVAL_S * 1e6:g} µs in time (the reader "
                         f"refuses them)")
    # Rounding moves a time by at most half a unit of the last decimal, so the spacing minus one unit stays
    # at least the reader's minimum (%.17g writes every time exactly).
    decimals = next((d for d in (7, 9, 12) if min_dt_s - 1.001 * 10.0**-d >= MIN_SAMPLE_INTERVAL_S), None)
    time_fmt = "%.17g" if decimals is None else f"%.{decimals}f"
    header = ",".join(XIO_COLUMNS if rec.mag_ut is not None else XIO_COLUMNS_NO_MAG)
    row_fmt = ",".join([time_fmt] + ["%.9g"] * (data.shape[1] - 1)) + "\n"
    out = io.StringIO()
    out.write(header + "\n")
    # One C-level %-format per block of rows (what np.savetxt does per row, ~2x faster; bounded memory).
    for i in range(0, data.shape[0], _WRITE_BLOCK_ROWS):
        block = data[i:i + _WRITE_BLOCK_ROWS]
        out.write((row_fmt * block.shape[0]) % tuple(block.ravel().tolist()))
    return out.getvalue()


def write_xio_csv(rec: ImuRecording, path: str | os.PathLike) -> None:
    """Write ``rec`` to ``path`` as x-io CSV (UTF-8, ``\\n`` line ends); see :func:`format_xio_csv`."""
    text = format_xio_csv(rec)
    with open(path, "wb") as fh:
        fh.write(text.encode("utf-8"))
