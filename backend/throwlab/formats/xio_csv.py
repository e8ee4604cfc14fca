"""x-io Technologies sensor CSV: reader and writer.

The format (x-io Fusion / NGIMU exports, sample in ``shared/data/formats/xio_fusion``): one header line, then
one comma-separated row per sample::

    Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),
    Accelerometer Y (g),Accelerometer Z (g),Magnetometer X (uT),Magnetometer Y (uT),Magnetometer Z (uT)

(one line in the file), or the same without the three magnetometer columns. Units are converted on reading:
deg/s → rad/s, g → m/s² (``STANDARD_GRAVITY_MPS2``), µT stays µT.

Reading is vectorised: numpy's C reader (``np.loadtxt``) converts the whole body at once; only when it
fails, or its result has a non-finite value, a time out of order or a missing row, does a per-line Python
pass run, which is the single authority on what is valid and produces the error message, naming the file,
line and column.
"""

from __future__ import annotations

import io
import math
import os
import re
from difflib import get_close_matches
from typing import Sequence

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

_DEG2RAD = np.pi / 180.0
_UTF8_BOM = b"\xef\xbb\xbf"
_WRITE_BLOCK_ROWS = 20_000


# ----------------------------------------------------------------------------------------------- reading


def read_xio_csv(source: str | os.PathLike | bytes, name: str | None = None) -> ImuRecording:
    """Read one x-io sensor CSV file.

    Args:
        source: a path to the file, or the file's content as bytes.
        name: the file name used in error messages; default the path's basename (``"<bytes>"`` for bytes).

    Returns:
        ImuRecording with ``t_s`` (N,) s, ``gyr_rps`` (N, 3) rad/s, ``acc_mps2`` (N, 3) m/s² and ``mag_ut``
        (N, 3) µT or None when the file has no magnetometer columns; all float64, freshly allocated.

    Raises:
        InputError: the file is missing, empty, has no samples, a wrong header (missing, unknown, extra or
            reordered column, wrong unit), a row with the wrong number of values, a cell that is not a
            finite number, or times that are not strictly increasing. The error names file, line and column.

    Tolerated: a UTF-8 byte-order mark, CRLF (or CR) line ends, spaces/tabs around cells, blank lines at the
    end of the file.
    """
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
        file = name if name is not None else "<bytes>"
    else:
        file = name if name is not None else os.path.basename(os.fspath(source))
        try:
            with open(source, "rb") as fh:
                data = fh.read()
        except FileNotFoundError:
            raise InputError(file, f"file not found: {os.fspath(source)}") from None
        except IsADirectoryError:
            raise InputError(file, f"is a folder, not a CSV file: {os.fspath(source)}") from None
    return _to_recording(_parse_xio_bytes(data, file), file)


def _parse_xio_bytes(data: bytes, file: str) -> np.ndarray:
    """Parse and validate x-io CSV content, in file units (the work of :func:`read_xio_csv`).

    Args:
        data: the file content.
        file: the file name for error messages.

    Returns:
        (N, 10) or (N, 7) float64 in file units and column order (s, deg/s, g[, uT]).

    Raises:
        InputError: as :func:`read_xio_csv`.
    """
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise InputError(file, "the file is UTF-16 text; save it as plain CSV (UTF-8)", line=1)
    if data.startswith(_UTF8_BOM):
        data = data[len(_UTF8_BOM):]
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    # Work on offsets into ``data``: the body of a long file is never copied as a whole.
    header_end = data.find(b"\n")
    header_end = len(data) if header_end < 0 else header_end
    body_start = min(header_end + 1, len(data))
    body_end = len(data)
    while body_end > body_start and data[body_end - 1] in b" \t\n":
        body_end -= 1
    header = data[:header_end].decode("utf-8", "replace")
    if body_end == body_start and not header.strip():
        raise InputError(file, "the file is empty; expected the x-io header line and one row per sample")
    columns = _check_header(header, file)
    if body_end == body_start:
        raise InputError(file, "no samples: the file has the header line but no data rows")
    n_cols = len(columns)

    body = data[body_start:body_end]
    try:  # the fast path: numpy's C reader; it decides nothing, the careful path names any problem
        parsed = np.loadtxt(io.BytesIO(body), delimiter=",", comments=None, dtype=np.float64, ndmin=2)
        ok = parsed.shape == (body.count(b"\n") + 1, n_cols) and _first_problem_row(parsed) is None
    except ValueError:
        ok = False
    if ok:
        return parsed
    return _slow_parse(body.decode("utf-8", "replace").split("\n"), 0, columns, file)


def _to_recording(data_ft: np.ndarray, file: str) -> ImuRecording:
    """(N, 7|10) file units → ImuRecording in SI units (new arrays)."""
    t_s = np.ascontiguousarray(data_ft[:, 0])
    gyr_rps = data_ft[:, 1:4] * _DEG2RAD
    with np.errstate(over="ignore"):
        acc_mps2 = data_ft[:, 4:7] * STANDARD_GRAVITY_MPS2
    if not np.isfinite(acc_mps2).all():  # only ~1e308 g overflows
        row, col = (int(i) for i in np.argwhere(~np.isfinite(acc_mps2))[0])
        raise InputError(file, f"value {data_ft[row, 4 + col]:g} g is far too large for an accelerometer",
                         line=row + 2, field=ACCEL_COLUMNS[col])
    mag_ut = np.ascontiguousarray(data_ft[:, 7:10]) if data_ft.shape[1] == 10 else None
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


def _slow_parse(lines: Sequence[str], start: int, columns: Sequence[str], file: str) -> np.ndarray:
    """Parse data rows ``start:`` one by one (row r is on file line r + 2); the authority on validity.

    Returns (len(lines) - start, n_cols) float64 in file units; raises InputError at the first problem
    (row structure, then cells left to right, then the time order against the previous row).
    """
    n_cols = len(columns)
    out = np.empty((len(lines) - start, n_cols))
    prev_t: float | None = None  # the first row parsed here is not compared with the row before it
    prev_line = 0
    for k, line in enumerate(lines[start:]):
        line_no = start + k + 2
        if not line.strip():
            raise InputError(file, f"empty line; expected {n_cols} values separated by commas", line=line_no)
        cells = line.split(",")
        if len(cells) != n_cols:
            n = len(cells)
            raise InputError(file, f"this row has {n} value{'s' if n != 1 else ''} but the header has "
                                   f"{n_cols} columns", line=line_no)
        row = out[k]
        for j, raw in enumerate(cells):
            cell = raw.strip()
            row[j] = _cell_value(cell, file, line_no, columns[j])
        t = float(row[0])
        if prev_t is not None:
            if t == prev_t:
                raise InputError(file, f"duplicate time {_cell_text(lines, start + k)} s: line {prev_line} has "
                                       f"the same time; times must increase from row to row",
                                 line=line_no, field=columns[0])
            if t < prev_t:
                raise InputError(file, f"time goes backwards: {_cell_text(lines, start + k)} s comes after "
                                       f"{_cell_text(lines, start + k - 1)} s on line {prev_line}",
                                 line=line_no, field=columns[0])
        prev_t, prev_line = t, line_no
    return out


def _cell_text(lines: Sequence[str], row: int, col: int = 0) -> str:
    """The text of one cell, as written (stripped), for messages."""
    return lines[row].split(",")[col].strip()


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
    return value


def _first_problem_row(data: np.ndarray) -> int | None:
    """First row index with a non-finite value or a time not above the previous row's, or None."""
    if data.shape[0] == 0:
        return None
    finite = np.isfinite(data).all(axis=1)
    bad_rows = np.flatnonzero(~finite)
    t = data[:, 0]
    bad_t = np.flatnonzero(~(t[1:] > t[:-1])) + 1
    candidates = [int(b[0]) for b in (bad_rows, bad_t) if b.size]
    return min(candidates) if candidates else None


# ----------------------------------------------------------------------------------------------- writing


def format_xio_csv(rec: ImuRecording) -> str:
    """The x-io CSV text of a recording (header, then one row per sample, ``\\n`` line ends).

    Args:
        rec: the samples (SI units); ``rec.mag_ut`` None writes the 7-column header.

    Returns:
        The file content. Sensor values are written in file units (deg/s, g, uT) with ``%.9g``, which
        round-trips float32 exactly and float64 to ~1e-9 relative. Times use 7 decimals (0.1 µs, as x-io
        writes them), or 9 or 12 when needed to keep every written time strictly above the previous one.

    Raises:
        ValueError: non-finite values, or times not strictly increasing (the file could not be read back).
    """
    cols = [rec.t_s[:, None], np.asarray(rec.gyr_rps) / _DEG2RAD,
            np.asarray(rec.acc_mps2) / STANDARD_GRAVITY_MPS2]
    if rec.mag_ut is not None:
        cols.append(np.asarray(rec.mag_ut))
    data = np.hstack(cols).astype(np.float64)
    if not np.isfinite(data).all():
        raise ValueError("cannot write non-finite values (NaN or infinity) to an x-io CSV")
    t = data[:, 0]
    if t.size > 1 and not (t[1:] > t[:-1]).all():
        raise ValueError("cannot write an x-io CSV whose times are not strictly increasing")
    # Rounding moves a time by at most half a unit of the last decimal, so a minimum spacing above one
    # unit keeps the written times strictly increasing.
    min_dt_s = float(np.min(np.diff(t))) if t.size > 1 else np.inf
    decimals = next((d for d in (7, 9, 12) if min_dt_s > 1.001 * 10.0**-d), None)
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
