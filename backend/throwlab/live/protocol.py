"""The live line protocol: one ASCII line per sample per sensor (``docs/live_protocol.md``).

::

    <sensor>,<seq>,<time_s>,<gx>,<gy>,<gz>,<ax>,<ay>,<az>[,<mx>,<my>,<mz>]\\n

``sensor`` is ``upper_arm`` or ``forearm`` (or ``UA`` / ``FA``; case-insensitive), ``seq`` an optional unsigned
per-sensor counter (may be empty), units those of the x-io CSV: s, deg/s, g, uT. ``#`` starts a comment line,
blank lines are ignored, CRLF is tolerated.

This module is pure (bytes in, arrays out). :class:`LineParser` takes a stream in arbitrary chunks and gives
back, per chunk, the new samples of each sensor in SI units (deg/s → rad/s, g → m/s² with
``STANDARD_GRAVITY_MPS2``, as the x-io reader converts), the verbatim bytes it consumed, the malformed lines
with their reasons, and running :class:`ParseStats`. A bad line is counted and reported, never raised.

Parsing is vectorised per chunk: the chunk is split once, lines are grouped by field count and sensor name,
and each group's numbers are converted by numpy in one call (row by row when a cell in the group is bad).
Only lines the fast path cannot take (comments, blank lines, unusual spellings, anything wrong) go through the
per-line parser, :func:`_parse_one`, which is the authority on what is valid and says why; both paths use
Python's ``float``/``int`` syntax, so they agree (a test checks it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import repeat
from typing import Iterator, Mapping, Sequence

import numpy as np

from throwlab.motion.recording import STANDARD_GRAVITY_MPS2, ImuRecording

#: Canonical sensor names, in code order (code 0 = upper arm, 1 = forearm).
SENSORS: tuple[str, str] = ("upper_arm", "forearm")
#: Accepted spellings (compared after stripping spaces and lower-casing) → canonical name.
SENSOR_ALIASES: Mapping[str, str] = {"upper_arm": "upper_arm", "ua": "upper_arm", "forearm": "forearm",
                                     "fa": "forearm"}
#: Field counts of a line without and with magnetometer.
N_FIELDS_NO_MAG = 9
N_FIELDS_MAG = 12
#: Largest sequence number (counters are unsigned, at most 32 bits).
SEQ_MAX = 2**32 - 1

# Reasons a line is malformed (the keys of ParseStats.malformed).
FIELD_COUNT = "field_count"              # not 9 or 12 fields, or not the sensor's layout
UNKNOWN_SENSOR = "unknown_sensor"
BAD_SEQ = "bad_seq"                      # seq not empty and not an unsigned decimal integer < 2^32
NOT_A_NUMBER = "not_a_number"
NOT_FINITE = "not_finite"                # NaN, inf, or too large (overflows in SI units)
TIME_BACKWARDS = "time_backwards"        # time not after the sensor's previous accepted sample
TOO_LONG = "too_long"                    # longer than max_line_bytes (the rest up to the newline is skipped)
TRUNCATED_BY_DISCONNECT = "truncated_by_disconnect"  # a partial line when the stream ended (flush)
REASONS: tuple[str, ...] = (FIELD_COUNT, UNKNOWN_SENSOR, BAD_SEQ, NOT_A_NUMBER, NOT_FINITE, TIME_BACKWARDS,
                            TOO_LONG, TRUNCATED_BY_DISCONNECT)

VALUE_FIELDS = ("time_s", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz")
_DEG2RAD = np.pi / 180.0
_SCALE = np.array([1.0, _DEG2RAD, _DEG2RAD, _DEG2RAD] + [STANDARD_GRAVITY_MPS2] * 3 + [1.0] * 3)
_CODE_BY_NAME = {name.encode(): SENSORS.index(canon) for name, canon in SENSOR_ALIASES.items()}
# Spellings the fast path recognises without stripping or lower-casing; anything else goes per line.
_FAST_CODES = {**_CODE_BY_NAME, **{k.upper(): v for k, v in _CODE_BY_NAME.items()}}
_EXCERPT_BYTES = 48
_WRITE_BLOCK_ROWS = 20_000


# ---------------------------------------------------------------------------------------------- results


@dataclass(frozen=True)
class MalformedLine:
    """One rejected line.

    Attributes:
        line_no: 1-based line number in the stream (every line counts: comments, blank, malformed).
        reason: one of :data:`REASONS`.
        message: what is wrong, in plain words.
        excerpt: the start of the line (at most 48 bytes, non-printable bytes escaped as in ``repr``).
    """

    line_no: int
    reason: str
    message: str
    excerpt: str


@dataclass(frozen=True)
class SensorSamples:
    """New samples of one sensor, time-first, SI units (freshly allocated arrays).

    Attributes:
        line_no: (N,) int64 stream line number of each sample.
        seq: (N,) int64 sequence number as sent, -1 where the line had none.
        t_s: (N,) device time, s, strictly increasing (also across batches, except after a clock restart:
            ``ParseStats.clock_restarts``).
        gyr_rps: (N, 3) angular velocity, rad/s.
        acc_mps2: (N, 3) specific force, m/s².
        mag_ut: (N, 3) magnetic field, µT, or None when this sensor's lines carry no magnetometer (or its
            layout is not known yet).
    """

    line_no: np.ndarray
    seq: np.ndarray
    t_s: np.ndarray
    gyr_rps: np.ndarray
    acc_mps2: np.ndarray
    mag_ut: np.ndarray | None

    @property
    def n_samples(self) -> int:
        return int(self.t_s.shape[0])

    def to_recording(self) -> ImuRecording:
        """The samples as an :class:`ImuRecording` (same arrays)."""
        return ImuRecording(self.t_s, self.gyr_rps, self.acc_mps2, self.mag_ut)


@dataclass(frozen=True)
class ParseStats:
    """Running counts of one stream (a snapshot; later feeds do not change it).

    Attributes:
        lines: complete lines seen (including a line dropped by :meth:`LineParser.flush`).
        samples: per sensor name, accepted samples ("lines ok").
        comments: ``#`` lines.
        blank: empty or whitespace-only lines.
        malformed: per reason in :data:`REASONS` (all keys present), rejected lines.
        examples: per reason, the first ``max_examples`` rejected lines.
        lost_samples: per sensor name, samples missing by sequence-number gaps (see the protocol doc).
        seq_resets: per sensor name, times the counter stepped back (or repeated) without wrapping; such a
            step is not counted as lost.
        clock_restarts: per sensor name, times the device clock started again after a break in the stream
            (see :meth:`LineParser.flush`).

    ``lines == lines_ok + comments + blank + n_malformed`` always holds.
    """

    lines: int
    samples: Mapping[str, int]
    comments: int
    blank: int
    malformed: Mapping[str, int]
    examples: Mapping[str, tuple[MalformedLine, ...]]
    lost_samples: Mapping[str, int]
    seq_resets: Mapping[str, int]
    clock_restarts: Mapping[str, int]

    @property
    def lines_ok(self) -> int:
        return sum(self.samples.values())

    @property
    def n_malformed(self) -> int:
        return sum(self.malformed.values())


@dataclass(frozen=True)
class ParsedBatch:
    """What one :meth:`LineParser.feed` (or :meth:`LineParser.flush`) consumed.

    Attributes:
        upper_arm, forearm: the new samples of each sensor.
        raw: the consumed bytes, verbatim (complete lines, the skipped part of an over-long line, or the
            fragment dropped by ``flush``); the pending partial line is not included until it completes.
            Joining ``raw`` of all batches gives back the stream exactly.
        n_lines: complete lines in this batch (every kind, as counted in ``ParseStats.lines``).
        malformed: the lines of this batch that were rejected, in stream order.
        stats: the stream's running counts after this batch.
    """

    upper_arm: SensorSamples
    forearm: SensorSamples
    raw: bytes
    n_lines: int
    malformed: tuple[MalformedLine, ...]
    stats: ParseStats

    def sensor(self, name: str) -> SensorSamples:
        """The samples of ``"upper_arm"`` or ``"forearm"``."""
        return self.upper_arm if SENSORS.index(name) == 0 else self.forearm

    @property
    def n_samples(self) -> int:
        return self.upper_arm.n_samples + self.forearm.n_samples


def _empty_samples(with_mag: bool) -> SensorSamples:
    return SensorSamples(np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0), np.empty((0, 3)),
                         np.empty((0, 3)), np.empty((0, 3)) if with_mag else None)


# Shared by every batch without samples of a sensor (zero-size arrays: nothing to modify).
_EMPTY_NO_MAG = _empty_samples(False)
_EMPTY_MAG = _empty_samples(True)


# ----------------------------------------------------------------------------------------------- parsing


def _excerpt(line: bytes) -> str:
    text = repr(line[:_EXCERPT_BYTES])[2:-1]
    return text + "…" if len(line) > _EXCERPT_BYTES else text


def _parse_one(line: bytes) -> tuple[str, object]:
    """Parse one line (CRLF already removed): the authority on validity.

    Returns ``("blank", None)``, ``("comment", None)``, ``("bad", (reason, message))`` or
    ``("ok", (code, n_fields, seq, values_si))`` with ``values_si`` a (n_fields - 2,) float64 array in SI units
    and ``seq`` -1 when empty. Time order and the sensor's layout are checked later, per sensor.
    """
    stripped = line.strip()
    if not stripped:
        return "blank", None
    if stripped.startswith(b"#"):
        return "comment", None
    cells = line.split(b",")
    if len(cells) not in (N_FIELDS_NO_MAG, N_FIELDS_MAG):
        return "bad", (FIELD_COUNT, f"{len(cells)} fields; expected {N_FIELDS_NO_MAG} (no magnetometer) or "
                                    f"{N_FIELDS_MAG}: sensor,seq,time_s,gx,gy,gz,ax,ay,az[,mx,my,mz]")
    code = _CODE_BY_NAME.get(cells[0].strip().lower())
    if code is None:
        return "bad", (UNKNOWN_SENSOR, f"unknown sensor {_excerpt(cells[0].strip())!r}; expected upper_arm, "
                                       f"forearm, UA or FA")
    tok = cells[1].strip()
    if not tok:
        seq = -1
    elif tok.isdigit() and len(tok) <= 10 and int(tok) <= SEQ_MAX:
        seq = int(tok)
    else:
        return "bad", (BAD_SEQ, f"sequence number {_excerpt(tok)!r} is not empty nor an unsigned integer "
                                f"below 2^32")
    values = np.empty(len(cells) - 2)
    for j, cell in enumerate(cells[2:]):
        try:
            v = float(cell)
        except ValueError:
            return "bad", (NOT_A_NUMBER, f"{VALUE_FIELDS[j]} is not a number: {_excerpt(cell.strip())!r}")
        if not math.isfinite(v):
            return "bad", (NOT_FINITE, f"{VALUE_FIELDS[j]} is not a finite number: {_excerpt(cell.strip())!r}")
        v *= float(_SCALE[j])
        if not math.isfinite(v):
            return "bad", (NOT_FINITE, f"{VALUE_FIELDS[j]} is too large: {_excerpt(cell.strip())!r}")
        values[j] = v
    return "ok", (code, len(cells), seq, values)


def _fast_seq(tokens: list[bytes]) -> tuple[np.ndarray, np.ndarray | None]:
    """Sequence fields → ((M,) int64, -1 for empty; (M,) bool rows taken, or None for all).

    Rows not taken (anything but plain digits below 2^32, or empty) are left to the per-line parser.
    """
    joined = b"".join(tokens)
    if not joined:
        return np.full(len(tokens), -1, dtype=np.int64), None
    if joined.isdigit() and max(map(len, tokens)) <= 10:
        seq = np.array([int(s) if s else -1 for s in tokens], dtype=np.int64)
        if seq.max() <= SEQ_MAX:
            return seq, None
    taken = [not s or (s.isdigit() and len(s) <= 10 and int(s) <= SEQ_MAX) for s in tokens]
    seq = np.array([int(s) if s and ok else -1 for s, ok in zip(tokens, taken)], dtype=np.int64)
    return seq, np.array(taken, dtype=bool)


def _rows_to_float(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(M, K) numeric fields → ((M, K) float64, (M,) bool rows that converted); after a bulk failure."""
    m, k = cells.shape
    out: list[float] = []
    taken = np.ones(m, dtype=bool)
    filler = [0.0] * k
    for r, row in enumerate(cells.tolist()):
        try:
            out.extend(list(map(float, row)))
        except ValueError:
            taken[r] = False
            out.extend(filler)
    return np.array(out, dtype=np.float64).reshape(m, k), taken


class LineParser:
    """Stateful parser of one stream; feed it chunks in arrival order. Not thread-safe (one owner).

    Args:
        max_examples: rejected lines kept per reason in ``ParseStats.examples``.
        max_line_bytes: longest accepted line (without its line end); a longer line is rejected as
            ``too_long`` and skipped up to its newline, so a stream without newlines cannot grow memory.
    """

    def __init__(self, *, max_examples: int = 5, max_line_bytes: int = 1024) -> None:
        self.max_examples = max_examples
        self.max_line_bytes = max_line_bytes
        self._partial = b""
        self._discarding = False
        self._next_line = 1
        self._layout: list[int | None] = [None, None]
        self._layout_line = [0, 0]
        self._last_t = [-math.inf, -math.inf]
        self._last_seq = [-1, -1]
        self._seq_max = [-1, -1]
        self._samples = [0, 0]
        self._lost = [0, 0]
        self._resets = [0, 0]
        self._clock_restarts = [0, 0]
        self._after_break = [False, False]
        self._comments = 0
        self._blank = 0
        self._malformed = dict.fromkeys(REASONS, 0)
        self._examples: dict[str, list[MalformedLine]] = {r: [] for r in REASONS}

    # ------------------------------------------------------------------------------------- public API

    @property
    def pending_bytes(self) -> int:
        """Bytes of the incomplete last line held until its newline arrives."""
        return len(self._partial)

    @property
    def stats(self) -> ParseStats:
        """A snapshot of the running counts."""
        return ParseStats(
            lines=self._next_line - 1,
            samples=dict(zip(SENSORS, self._samples)),
            comments=self._comments,
            blank=self._blank,
            malformed=dict(self._malformed),
            examples={r: tuple(v) for r, v in self._examples.items()},
            lost_samples=dict(zip(SENSORS, self._lost)),
            seq_resets=dict(zip(SENSORS, self._resets)),
            clock_restarts=dict(zip(SENSORS, self._clock_restarts)),
        )

    def feed(self, data: bytes) -> ParsedBatch:
        """Consume the next chunk of the stream (any size; lines may be split across chunks).

        Returns:
            The complete lines' samples per sensor in SI units, their verbatim bytes, the rejected lines and
            the running stats. Never raises on bad data.
        """
        data = bytes(data)
        raw: list[bytes] = []
        bad: list[MalformedLine] = []
        n0 = self._next_line
        if self._discarding:  # the rest of an over-long line, already counted
            i = data.find(b"\n")
            if i < 0:
                return self._batch([], data, bad, n0)
            raw.append(data[:i + 1])
            data = data[i + 1:]
            self._discarding = False
        buf = self._partial + data if self._partial else data
        end = buf.rfind(b"\n")
        found: list = []
        if end >= 0:
            complete, self._partial = buf[:end + 1], buf[end + 1:]
            found = self._parse_complete(complete, bad)
            raw.append(complete)
        else:
            self._partial = buf
        if len(self._partial) - self._partial.endswith(b"\r") > self.max_line_bytes:
            self._reject(bad, self._next_line, TOO_LONG,
                         f"no line end within {self.max_line_bytes} bytes; skipped up to the next newline",
                         self._partial)
            self._next_line += 1
            raw.append(self._partial)
            self._partial = b""
            self._discarding = True
        return self._batch(found, b"".join(raw), bad, n0)

    def flush(self, reason: str = TRUNCATED_BY_DISCONNECT) -> ParsedBatch:
        """End of the stream (e.g. the device disconnected): drop a pending partial line as malformed.

        Args:
            reason: the reason it is counted under (default ``truncated_by_disconnect``).

        Returns:
            A batch without samples; ``raw`` is the dropped fragment (no newline added), ``malformed`` names
            it.

        What follows is taken as the same device's stream (a reconnect): time and sequence references are
        kept, so sequence gaps over the break count as lost samples — unless the device restarted: when a
        sensor's first good line after the break is not later than its last sample, its clock is taken to
        have started again (``ParseStats.clock_restarts``) and its time and sequence references start afresh.
        """
        bad: list[MalformedLine] = []
        n0 = self._next_line
        fragment, self._partial = self._partial, b""
        self._discarding = False
        self._after_break = [True, True]
        if fragment:
            self._reject(bad, self._next_line, reason, "the line was cut off: the stream ended before its "
                                                       "newline", fragment)
            self._next_line += 1
        return self._batch([], fragment, bad, n0)

    # ------------------------------------------------------------------------------------- internals

    @staticmethod
    def _reject(bad: list[MalformedLine], line_no: int, reason: str, message: str, line: bytes) -> None:
        bad.append(MalformedLine(int(line_no), reason, message, _excerpt(line)))

    def _batch(self, found: list, raw: bytes, bad: list[MalformedLine], n0: int) -> ParsedBatch:
        per_sensor = [self._empty(c) for c in range(2)]
        for code, samples in found:
            per_sensor[code] = samples
        bad.sort(key=lambda m: m.line_no)  # counted in stream order, whatever order they were found in
        for m in bad:
            self._malformed[m.reason] += 1
            if len(self._examples[m.reason]) < self.max_examples:
                self._examples[m.reason].append(m)
        return ParsedBatch(per_sensor[0], per_sensor[1], raw, self._next_line - n0, tuple(bad), self.stats)

    def _empty(self, code: int) -> SensorSamples:
        return _EMPTY_MAG if self._layout[code] == N_FIELDS_MAG else _EMPTY_NO_MAG

    def _parse_complete(self, text: bytes, bad: list[MalformedLine]) -> list[tuple[int, SensorSamples]]:
        """Parse complete lines (``text`` ends with ``\\n``); returns (code, samples) per sensor with samples."""
        line0 = self._next_line
        arr = np.frombuffer(text, dtype=np.uint8)
        ends = (arr == 10).nonzero()[0]  # (n,) position of each line's newline
        n = int(ends.size)
        self._next_line += n
        commas_before = np.searchsorted((arr == 44).nonzero()[0], ends)
        n_fields = commas_before + 1
        n_fields[1:] -= commas_before[:-1]
        too_long = None
        if len(text) > self.max_line_bytes:
            lengths = ends.copy()
            lengths[1:] -= ends[:-1] + 1
            lengths -= (arr[np.maximum(ends - 1, 0)] == 13) & (lengths > 0)  # a CR before the LF
            too_long = lengths > self.max_line_bytes
            too_long = too_long if too_long.any() else None
        norm = text.replace(b"\r\n", b"\n") if b"\r" in text else text
        slow = np.ones(n, dtype=bool)
        # candidates[(code, n_fields)] = list of (line index (M,), seq (M,), values SI (M, n_fields - 2))
        candidates: dict[tuple[int, int], list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}

        nf0 = int(n_fields[0])
        uniform = too_long is None and nf0 in (N_FIELDS_NO_MAG, N_FIELDS_MAG) and bool((n_fields == nf0).all())
        flat = None
        for nf in (nf0,) if uniform else (N_FIELDS_NO_MAG, N_FIELDS_MAG):
            if uniform:  # the usual chunk: every line has the same field count
                sel = np.arange(n)
                flat = np.array(norm.replace(b"\n", b",").split(b","), dtype=object)
                cells = flat[:-1].reshape(n, nf)
            else:
                in_group = n_fields == nf
                if too_long is not None:
                    in_group &= ~too_long
                sel = in_group.nonzero()[0]
                if sel.size == 0:
                    continue
                if flat is None:
                    flat = np.array(norm.replace(b"\n", b",").split(b","), dtype=object)
                first_field = np.cumsum(n_fields) - n_fields
                cells = flat[first_field[sel][:, None] + np.arange(nf)]
            codes = np.fromiter(map(_FAST_CODES.get, cells[:, 0], repeat(-1)), np.int8, sel.size)
            known = codes >= 0
            if not known.all():
                sel, cells, codes = sel[known], cells[known], codes[known]
            if sel.size == 0:
                continue
            seq, seq_taken = _fast_seq(cells[:, 1].tolist())
            try:
                values, taken = cells[:, 2:].astype(np.float64), seq_taken
            except ValueError:  # a bad cell somewhere: convert row by row
                values, taken = _rows_to_float(cells[:, 2:])
                taken = taken if seq_taken is None else taken & seq_taken
            with np.errstate(over="ignore", invalid="ignore"):
                values *= _SCALE[:nf - 2]
            good = np.isfinite(values).all(axis=1)
            if taken is not None:
                good &= taken
            if not good.all():
                sel, seq, values, codes = sel[good], seq[good], values[good], codes[good]
                if sel.size == 0:
                    continue
            slow[sel] = False
            n_fa = int(np.count_nonzero(codes))
            if n_fa in (0, sel.size):
                candidates.setdefault((int(n_fa > 0), nf), []).append((sel, seq, values))
            else:
                is_fa = codes.astype(bool)
                is_ua = ~is_fa
                candidates.setdefault((0, nf), []).append((sel[is_ua], seq[is_ua], values[is_ua]))
                candidates.setdefault((1, nf), []).append((sel[is_fa], seq[is_fa], values[is_fa]))

        if slow.any():
            lines = norm.split(b"\n")
            per_line: dict[tuple[int, int], list[tuple[int, int, np.ndarray]]] = {}
            for i in np.flatnonzero(slow).tolist():
                if too_long is not None and too_long[i]:
                    self._reject(bad, line0 + i, TOO_LONG, f"longer than {self.max_line_bytes} bytes", lines[i])
                    continue
                kind, info = _parse_one(lines[i])
                if kind == "ok":
                    code, nf, seq_i, vals = info
                    per_line.setdefault((code, nf), []).append((i, seq_i, vals))
                elif kind == "bad":
                    self._reject(bad, line0 + i, info[0], info[1], lines[i])
                elif kind == "comment":
                    self._comments += 1
                else:
                    self._blank += 1
            for key, rows in per_line.items():
                candidates.setdefault(key, []).append((np.array([r[0] for r in rows], dtype=np.int64),
                                                       np.array([r[1] for r in rows], dtype=np.int64),
                                                       np.array([r[2] for r in rows])))

        found = []
        for code in (0, 1):
            samples = self._accept(code, candidates, line0, norm, bad)
            if samples is not None:
                found.append((code, samples))
        return found

    def _accept(self, code: int, candidates: dict, line0: int, norm: bytes,
                bad: list[MalformedLine]) -> SensorSamples | None:
        """Check one sensor's candidate lines for layout, time order and sequence gaps; update the state."""
        groups = {nf: candidates.get((code, nf), []) for nf in (N_FIELDS_NO_MAG, N_FIELDS_MAG)}
        if not any(groups.values()):
            return None
        name = SENSORS[code]
        if self._layout[code] is None:  # the first line of a sensor fixes its layout
            firsts = {nf: min(int(p[0][0]) for p in parts) for nf, parts in groups.items() if parts}
            first_nf = min(firsts, key=firsts.get)
            self._layout[code] = first_nf
            self._layout_line[code] = line0 + firsts[first_nf]
        layout = self._layout[code]
        lines = None
        for nf, parts in groups.items():
            if nf != layout and parts:
                lines = lines if lines is not None else norm.split(b"\n")
                for i in np.concatenate([p[0] for p in parts]).tolist():
                    self._reject(bad, line0 + i, FIELD_COUNT,
                                 f"{nf} fields, but {name} lines have {layout} fields (set by its first line, "
                                 f"line {self._layout_line[code]})", lines[i])
        parts = groups[layout]
        if not parts:
            return None
        if len(parts) == 1:
            idx, seq, values = parts[0]
        else:
            idx = np.concatenate([p[0] for p in parts])
            seq = np.concatenate([p[1] for p in parts])
            values = np.concatenate([p[2] for p in parts])
            order = np.argsort(idx, kind="stable")
            idx, seq, values = idx[order], seq[order], values[order]

        t = values[:, 0]
        if self._after_break[code]:
            self._after_break[code] = False
            if t[0] <= self._last_t[code]:  # the device restarted (its clock begins again)
                self._clock_restarts[code] += 1
                self._last_t[code], self._last_seq[code], self._seq_max[code] = -math.inf, -1, -1
        if t[0] > self._last_t[code] and (t[1:] > t[:-1]).all():
            ok = None
        else:
            t_before = np.maximum.accumulate(np.concatenate([[self._last_t[code]], t]))[:-1]
            ok = t > t_before
        if ok is not None and not ok.all():
            lines = lines if lines is not None else norm.split(b"\n")
            for k in np.flatnonzero(~ok).tolist():
                self._reject(bad, line0 + int(idx[k]), TIME_BACKWARDS,
                             f"time {float(t[k])!r} s is not after the previous {name} sample's "
                             f"{float(t_before[k])!r} s",
                             lines[int(idx[k])])
            idx, seq, values = idx[ok], seq[ok], values[ok]
            if idx.size == 0:
                return None

        self._count_gaps(code, seq)
        self._last_t[code] = float(values[-1, 0])
        self._samples[code] += int(idx.size)
        return SensorSamples(
            line_no=idx + line0,
            seq=seq,
            t_s=np.ascontiguousarray(values[:, 0]),
            gyr_rps=np.ascontiguousarray(values[:, 1:4]),
            acc_mps2=np.ascontiguousarray(values[:, 4:7]),
            mag_ut=np.ascontiguousarray(values[:, 7:10]) if layout == N_FIELDS_MAG else None,
        )

    def _count_gaps(self, code: int, seq: np.ndarray) -> None:
        """Lost samples from sequence gaps between consecutive accepted samples (both with a seq).

        The counter is taken as 16-bit while it has never exceeded 65535, else 32-bit (modulus ``M``).
        Forward step ``d = s - p > 0``: ``d - 1`` lost. Step back by at least ``M / 2``: a wrap-around,
        ``s + M - p - 1`` lost. Smaller step back or a repeat: a counter reset, nothing lost.
        """
        last = self._last_seq[code]
        if seq[0] >= 0 and (last < 0 or seq[0] == last + 1) and (seq[1:] - seq[:-1] == 1).all():
            self._last_seq[code] = int(seq[-1])  # the usual case: consecutive, nothing lost
            self._seq_max[code] = max(self._seq_max[code], int(seq[-1]))
            return
        prev = np.concatenate([[last], seq[:-1]])
        high = np.maximum.accumulate(np.concatenate([[self._seq_max[code]], seq]))
        pair = (prev >= 0) & (seq >= 0)
        if pair.any():
            p, s = prev[pair], seq[pair]
            modulus = np.where(high[:-1][pair] > 0xFFFF, 2**32, 2**16)
            forward = s > p
            wrap = ~forward & (p - s >= modulus // 2)
            lost = np.where(forward, s - p - 1, np.where(wrap, s + modulus - p - 1, 0))
            self._lost[code] += int(lost.sum())
            self._resets[code] += int((~forward & ~wrap).sum())
        self._last_seq[code] = int(seq[-1])
        self._seq_max[code] = int(high[-1])


# ----------------------------------------------------------------------------------------------- writing


def _canonical_spelling(sensor: str) -> str:
    if sensor.strip().lower() not in SENSOR_ALIASES or sensor != sensor.strip():
        raise ValueError(f"unknown sensor {sensor!r}; expected upper_arm, forearm, UA or FA")
    return sensor


#: What a live server appends to a stored stream where the device went away (a forwarding client said so, or a
#: server-side serial port closed): a line cut off there reads as malformed, never as a sample, and whoever
#: re-reads the file (:func:`stream_batches`) flushes the parser there, as the live parser was.
DEVICE_MARKER = b"\n# throwlab: device disconnected\n"


def stream_batches(parser: LineParser, data: bytes, chunk_bytes: int = 256 << 10) -> Iterator[ParsedBatch]:
    """A stored raw stream, fed to ``parser`` as the live server fed it: in pieces of ``chunk_bytes``, and
    ``parser.flush()`` before each :data:`DEVICE_MARKER` (whose bytes are then fed like any others).

    Yields every batch (the flush batches too); joining their ``raw`` gives ``data`` back."""
    pos = 0
    while pos <= len(data):
        at = data.find(DEVICE_MARKER, pos)
        end = len(data) if at < 0 else at
        for i in range(pos, end, chunk_bytes):
            yield parser.feed(data[i:min(i + chunk_bytes, end)])
        if at < 0:
            return
        yield parser.flush()
        yield parser.feed(DEVICE_MARKER)
        pos = at + len(DEVICE_MARKER)


def format_lines(sensor: str, seq: np.ndarray | None, t_s: np.ndarray, gyr_dps: np.ndarray, acc_g: np.ndarray,
                 mag_ut: np.ndarray | None = None) -> bytes:
    """Protocol lines of N samples of one sensor (vectorised; for simulators and tests).

    Args:
        sensor: an accepted sensor spelling (``upper_arm``, ``forearm``, ``UA``, ``FA``, any case); written
            as given.
        seq: (N,) unsigned integers below 2^32, or None to leave the field empty.
        t_s: (N,) device time, s; written with 6 decimals (µs).
        gyr_dps: (N, 3) angular velocity, deg/s; acc_g: (N, 3) specific force, g; mag_ut: (N, 3) µT or None
            (9-field lines). Written with ``%.7g`` (float32 precision, what an IMU delivers).

    Returns:
        ASCII bytes, one ``\\n``-terminated line per sample.

    Raises:
        ValueError: unknown sensor, wrong shapes, a non-finite value, or a seq outside [0, 2^32).
    """
    name = _canonical_spelling(sensor)
    t = np.asarray(t_s, dtype=np.float64)
    n = t.shape[0]
    cols = [t.reshape(n, 1), np.asarray(gyr_dps, dtype=np.float64), np.asarray(acc_g, dtype=np.float64)]
    if mag_ut is not None:
        cols.append(np.asarray(mag_ut, dtype=np.float64))
    if t.ndim != 1 or any(c.shape != (n, 3) for c in cols[1:]):
        raise ValueError(f"expected t_s (N,) and (N, 3) sensor arrays, got {[c.shape for c in cols]}")
    data = np.hstack(cols)
    if not np.isfinite(data).all():
        raise ValueError("cannot write non-finite values (NaN or infinity)")
    value_fmt = ",".join(["%.6f"] + ["%.7g"] * (data.shape[1] - 1)) + "\n"
    if seq is None:
        row_fmt = f"{name},," + value_fmt
    else:
        s = np.asarray(seq)
        if s.shape != (n,) or (n and (s.dtype.kind not in "iu" or s.min() < 0 or s.max() > SEQ_MAX)):
            raise ValueError("seq must have shape (N,) with integer values in [0, 2^32)")
        row_fmt = f"{name},%d," + value_fmt
        data = np.hstack([s.astype(np.float64).reshape(n, 1), data])
    out = []
    for i in range(0, n, _WRITE_BLOCK_ROWS):
        block = data[i:i + _WRITE_BLOCK_ROWS]
        out.append((row_fmt * block.shape[0]) % tuple(block.ravel().tolist()))
    return "".join(out).encode("ascii")


def format_line(sensor: str, seq: int | None, t_s: float, gyr_dps: Sequence[float], acc_g: Sequence[float],
                mag_ut: Sequence[float] | None = None) -> bytes:
    """One protocol line (see :func:`format_lines`): ``gyr_dps``, ``acc_g``, ``mag_ut`` are (3,)."""
    return format_lines(sensor, None if seq is None else np.array([seq]), np.array([t_s]),
                        np.asarray(gyr_dps, dtype=np.float64).reshape(1, 3),
                        np.asarray(acc_g, dtype=np.float64).reshape(1, 3),
                        None if mag_ut is None else np.asarray(mag_ut, dtype=np.float64).reshape(1, 3))


def _sensor_lines(name: str, rec: ImuRecording, i0: int, i1: int, fs_hz: float,
                  seq_modulus: int | None) -> list[bytes]:
    if i1 <= i0:
        return []
    seq = None
    if seq_modulus is not None:
        seq = np.rint((rec.t_s[i0:i1] - rec.t_s[0]) * fs_hz).astype(np.int64) % seq_modulus
    text = format_lines(name, seq, rec.t_s[i0:i1], rec.gyr_rps[i0:i1] / _DEG2RAD,
                        rec.acc_mps2[i0:i1] / STANDARD_GRAVITY_MPS2,
                        None if rec.mag_ut is None else rec.mag_ut[i0:i1])
    return text.splitlines(keepends=True)


def recording_to_lines(upper: ImuRecording, forearm: ImuRecording, *, seq_modulus: int | None = 2**16,
                       block_samples: int = 5000) -> Iterator[bytes]:
    """A simulated device: the protocol lines of two recordings, interleaved in time order.

    Args:
        upper, forearm: the two sensors' recordings (SI units), written in file units.
        seq_modulus: the sequence counter is the sample's index on the recording's nominal grid,
            ``round((t - t[0]) * fs_hz)``, modulo this (so dropped samples show up as sequence gaps);
            None leaves the seq field empty.
        block_samples: lines are formatted this many upper-arm samples at a time (bounded memory).

    Yields:
        One line (bytes, ``\\n``-terminated) per sample; at equal times the upper arm comes first.
    """
    n_u, n_f = upper.n_samples, forearm.n_samples
    fs_u, fs_f = (r.fs_hz if r.n_samples > 1 else 1.0 for r in (upper, forearm))
    i0 = j0 = 0
    while i0 < n_u or j0 < n_f:
        i1 = min(i0 + block_samples, n_u)
        j1 = n_f if i1 >= n_u else int(np.searchsorted(forearm.t_s, upper.t_s[i1], side="left"))
        j1 = max(j1, j0)
        lines = (_sensor_lines(SENSORS[0], upper, i0, i1, fs_u, seq_modulus)
                 + _sensor_lines(SENSORS[1], forearm, j0, j1, fs_f, seq_modulus))
        t = np.concatenate([upper.t_s[i0:i1], forearm.t_s[j0:j1]])
        who = np.concatenate([np.zeros(i1 - i0, np.int8), np.ones(j1 - j0, np.int8)])
        for k in np.lexsort((who, t)).tolist():
            yield lines[k]
        i0, j0 = i1, j1
