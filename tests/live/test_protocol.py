"""The live line protocol: round trips, every kind of malformed line, sequence gaps, chunking, the writer."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from throwlab.live import protocol
from throwlab.live.protocol import (
    REASONS,
    SENSORS,
    LineParser,
    ParsedBatch,
    format_line,
    format_lines,
    recording_to_lines,
)
from throwlab.motion.recording import STANDARD_GRAVITY_MPS2, ImuRecording

DEG = math.pi / 180.0
G = STANDARD_GRAVITY_MPS2
SPELLINGS = {"upper_arm": ("upper_arm", "UA", "ua", "Upper_Arm", "UPPER_ARM"),
             "forearm": ("forearm", "FA", "fa", "Forearm", "FOREARM")}
HYP = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def feed_chunks(parser: LineParser, data: bytes, cuts: list[int]) -> list[ParsedBatch]:
    """Feed ``data`` cut at the (sorted, deduplicated) positions ``cuts``."""
    edges = [0, *sorted({c for c in cuts if 0 < c < len(data)}), len(data)]
    return [parser.feed(data[a:b]) for a, b in zip(edges[:-1], edges[1:])]


def joined(batches: list[ParsedBatch], sensor: str) -> dict[str, np.ndarray]:
    parts = [b.sensor(sensor) for b in batches]
    out = {k: np.concatenate([getattr(p, k) for p in parts]) for k in ("line_no", "seq", "t_s", "gyr_rps",
                                                                       "acc_mps2")}
    mags = [p.mag_ut for p in parts if p.mag_ut is not None]
    out["mag_ut"] = np.concatenate(mags) if mags else None
    return out


def assert_same_result(a: list[ParsedBatch], b: list[ParsedBatch]) -> None:
    for sensor in SENSORS:
        ja, jb = joined(a, sensor), joined(b, sensor)
        for k in ja:
            if ja[k] is None or jb[k] is None:
                assert ja[k] is None and jb[k] is None, k
            else:
                np.testing.assert_array_equal(ja[k], jb[k], err_msg=f"{sensor}.{k}")
    assert [m for x in a for m in x.malformed] == [m for x in b for m in x.malformed]
    assert a[-1].stats == b[-1].stats
    assert b"".join(x.raw for x in a) == b"".join(x.raw for x in b)


def one(line: bytes, parser: LineParser | None = None) -> ParsedBatch:
    return (parser or LineParser()).feed(line)


# --------------------------------------------------------------------------------------------- round trip

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def sensor_stream(draw, sensor: str):
    """One sensor's samples in file units, and how they are written."""
    n = draw(st.integers(0, 40))
    spacing = draw(st.lists(st.floats(1e-5, 0.5), min_size=n, max_size=n))
    t0 = draw(st.floats(0.0, 1e5))
    t_s = t0 + np.cumsum(spacing) if n else np.empty(0)
    def vec(lim):
        return np.array(draw(st.lists(st.tuples(*[st.floats(-lim, lim)] * 3), min_size=n, max_size=n)),
                        dtype=float).reshape(n, 3)
    gyr, acc = vec(4000.0), vec(200.0)
    mag = vec(5000.0) if draw(st.booleans()) else None
    seq_kind = draw(st.sampled_from(["none", "16", "32"]))
    seq = None
    if seq_kind != "none":  # start near the wrap, so the round trip crosses it
        modulus = 2**16 if seq_kind == "16" else 2**32
        start = modulus - draw(st.integers(1, 50))
        seq = (start + np.arange(n, dtype=np.int64)) % modulus
    name = draw(st.sampled_from(SPELLINGS[sensor]))
    return dict(name=name, seq=seq, t_s=t_s, gyr=gyr, acc=acc, mag=mag)


@HYP
@given(ua=sensor_stream("upper_arm"), fa=sensor_stream("forearm"), data=st.data())
def test_round_trip_in_random_chunks(ua, fa, data):
    """format → interleave → feed in random chunks → the same samples, to the printed precision."""
    lines = {}
    for sensor, s in (("upper_arm", ua), ("forearm", fa)):
        text = format_lines(s["name"], s["seq"], s["t_s"], s["gyr"], s["acc"], s["mag"])
        lines[sensor] = text.splitlines(keepends=True)
    order = data.draw(st.permutations(["upper_arm"] * len(lines["upper_arm"]) + ["forearm"] * len(lines["forearm"])))
    its = {k: iter(v) for k, v in lines.items()}
    stream = b"".join(next(its[k]) for k in order)
    if data.draw(st.booleans()):
        stream = stream.replace(b"\n", b"\r\n")
    cuts = data.draw(st.lists(st.integers(0, max(len(stream), 1)), max_size=30))
    parser = LineParser()
    batches = feed_chunks(parser, stream, cuts) or [parser.feed(b"")]
    assert b"".join(b.raw for b in batches) == stream
    stats = batches[-1].stats
    assert stats.n_malformed == 0 and stats.lines == len(order) and parser.pending_bytes == 0
    assert stats.lost_samples == {"upper_arm": 0, "forearm": 0}  # seq wraps at 2^16 / 2^32 are no gaps
    assert stats.seq_resets == {"upper_arm": 0, "forearm": 0}
    for sensor, s in (("upper_arm", ua), ("forearm", fa)):
        got = joined(batches, sensor)
        n = s["t_s"].shape[0]
        assert got["t_s"].shape == (n,)
        # exactly what the printed text says, converted as the x-io reader converts
        printed = lambda x, f: np.array([float(f % v) for v in x.ravel()]).reshape(x.shape)
        np.testing.assert_array_equal(got["t_s"], printed(s["t_s"], "%.6f"))
        np.testing.assert_array_equal(got["gyr_rps"], printed(s["gyr"], "%.7g") * DEG)
        np.testing.assert_array_equal(got["acc_mps2"], printed(s["acc"], "%.7g") * G)
        # and that is the original to the printed precision
        np.testing.assert_allclose(got["t_s"], s["t_s"], rtol=0, atol=5.001e-7)
        np.testing.assert_allclose(got["gyr_rps"], s["gyr"] * DEG, rtol=5.001e-7, atol=1e-300)
        np.testing.assert_allclose(got["acc_mps2"], s["acc"] * G, rtol=5.001e-7, atol=1e-300)
        if s["mag"] is None or n == 0:
            assert got["mag_ut"] is None or got["mag_ut"].shape == (0, 3)
        else:
            np.testing.assert_array_equal(got["mag_ut"], printed(s["mag"], "%.7g"))
        expected_seq = np.full(n, -1) if s["seq"] is None else s["seq"]
        np.testing.assert_array_equal(got["seq"], expected_seq)
        assert stats.samples[sensor] == n


def test_fixed_example_in_si_units():
    b = one(b"upper_arm,17,1.250000,90,-180,0.5,0,0,1,20.5,-3,40\n"
            b"FA,,1.250000,1,2,3,0.5,-0.5,2\n")
    ua, fa = b.upper_arm, b.forearm
    assert ua.seq.tolist() == [17] and ua.line_no.tolist() == [1]
    np.testing.assert_array_equal(ua.t_s, [1.25])
    np.testing.assert_allclose(ua.gyr_rps, [[math.pi / 2, -math.pi, 0.5 * DEG]], rtol=1e-15)
    np.testing.assert_array_equal(ua.acc_mps2, [[0.0, 0.0, 9.80665]])
    np.testing.assert_array_equal(ua.mag_ut, [[20.5, -3.0, 40.0]])
    assert fa.seq.tolist() == [-1] and fa.mag_ut is None and fa.line_no.tolist() == [2]
    np.testing.assert_array_equal(fa.acc_mps2, [[0.5 * G, -0.5 * G, 2 * G]])
    rec = ua.to_recording()
    assert isinstance(rec, ImuRecording) and rec.has_mag and rec.n_samples == 1


def test_names_any_case_spaces_around_fields_comments_blank_crlf():
    stream = (b"# throwlab live, fw 1.0\r\n"
              b"\r\n"
              b"   \n"
              b" Upper_Arm , 3 , 0.5 , 1 , 2 , 3 , 0 , 0 , 1 \r\n"
              b"  # indented comment\n"
              b"fA,4,0.5,1,2,3,0,0,1\n")
    b = one(stream)
    assert b.upper_arm.seq.tolist() == [3] and b.forearm.seq.tolist() == [4]
    np.testing.assert_allclose(b.upper_arm.gyr_rps, [[DEG, 2 * DEG, 3 * DEG]])
    assert b.stats.comments == 2 and b.stats.blank == 2 and b.stats.n_malformed == 0
    assert b.upper_arm.line_no.tolist() == [4] and b.forearm.line_no.tolist() == [6]


def test_per_line_path_agrees_with_vectorised_path(monkeypatch):
    """The same good lines parsed in bulk, row by row (a bad cell in their group) and one by one (spellings
    the bulk path leaves to the per-line parser) give the same samples."""
    rng = np.random.default_rng(3)
    n = 200
    t = np.cumsum(rng.uniform(1e-4, 1e-2, n))
    gyr, acc, mag = rng.normal(0, 500, (n, 3)), rng.normal(0, 5, (n, 3)), rng.normal(0, 50, (n, 3))
    def stream(ua: str, fa: str) -> bytes:
        return (format_lines(ua, np.arange(n), t, gyr, acc) + format_lines(fa, None, t, gyr, acc, mag))
    calls = []
    real = protocol._parse_one
    monkeypatch.setattr(protocol, "_parse_one", lambda line: calls.append(line) or real(line))
    bulk = LineParser().feed(stream("UA", "forearm"))
    assert calls == []
    bad = b"UA,,0,x,0,0,0,0,0\nforearm,,0,0,0,0,0,0,0,0,0,nope\n"
    rows = LineParser().feed(bad + stream("UA", "forearm"))
    assert len(calls) == 2 and [m.reason for m in rows.malformed] == ["not_a_number", "not_a_number"]
    one_by_one = LineParser().feed(stream("Ua", "Forearm"))
    assert len(calls) == 2 + 2 * n and one_by_one.stats.n_malformed == 0
    for other, shift in ((rows, 2), (one_by_one, 0)):
        for sensor in SENSORS:
            f, s = bulk.sensor(sensor), other.sensor(sensor)
            for k in ("seq", "t_s", "gyr_rps", "acc_mps2"):
                np.testing.assert_array_equal(getattr(f, k), getattr(s, k))
            np.testing.assert_array_equal(f.line_no + shift, s.line_no)
        np.testing.assert_array_equal(bulk.forearm.mag_ut, other.forearm.mag_ut)


# ---------------------------------------------------------------------------------------- malformed lines

GOOD_UA = b"UA,1,1.0,1,2,3,0,0,1\n"  # a 9-field upper-arm line at t = 1 s

MALFORMED = [
    # (line, reason, a word the message must contain)
    (b"UA,2,2.0,1,2,3\n", "field_count", "6 fields"),
    (b"UA,2,2.0,1,2,3,0,0,1,5\n", "field_count", "10 fields"),
    (b",,,\n", "field_count", "4 fields"),
    (b"UA,2,2.0,1,2,3,0,0,1,7,8,9\n", "field_count", "upper_arm lines have 9 fields"),  # layout fixed
    (b"wrist,2,2.0,1,2,3,0,0,1\n", "unknown_sensor", "'wrist'"),
    (b"upper arm,2,2.0,1,2,3,0,0,1\n", "unknown_sensor", "upper arm"),
    (b",2,2.0,1,2,3,0,0,1\n", "unknown_sensor", "''"),
    (b"UA,-2,2.0,1,2,3,0,0,1\n", "bad_seq", "'-2'"),
    (b"UA,2.0,2.0,1,2,3,0,0,1\n", "bad_seq", "'2.0'"),
    (b"UA,4294967296,2.0,1,2,3,0,0,1\n", "bad_seq", "2^32"),
    (b"UA,0x1f,2.0,1,2,3,0,0,1\n", "bad_seq", "0x1f"),
    (b"UA,2,2.0,1,2,3,0,0,\n", "not_a_number", "az"),
    (b"UA,2,two,1,2,3,0,0,1\n", "not_a_number", "time_s"),
    (b"UA,2,2.0,1,2,3,0,0,1;\n", "not_a_number", "'1;'"),
    (b"UA,2,2.0,1,2\xff,3,0,0,1\n", "not_a_number", "\\xff"),
    (b"UA,2,2.0,nan,2,3,0,0,1\n", "not_finite", "gx"),
    (b"UA,2,2.0,1,2,3,0,-Infinity,1\n", "not_finite", "ay"),
    (b"UA,2,inf,1,2,3,0,0,1\n", "not_finite", "time_s"),
    (b"UA,2,2.0,1,2,1e999,0,0,1\n", "not_finite", "gz"),
    (b"UA,2,2.0,1,2,3,0,0,1e308\n", "not_finite", "too large"),  # finite in g, not in m/s²
    (b"UA,2,1.0,1,2,3,0,0,1\n", "time_backwards", "1.0 s is not after"),  # equal time
    (b"ua,2,0.5,1,2,3,0,0,1\n", "time_backwards", "0.5 s"),
]


@pytest.mark.parametrize("line,reason,word", MALFORMED)
@pytest.mark.parametrize("bulk", [True, False], ids=["with-good-lines", "alone"])
def test_malformed_line_is_counted_with_reason_and_never_raises(line, reason, word, bulk):
    """After a good line, the bad one is rejected with its reason, line number and excerpt; the next good
    line still parses. ``bulk``: in one chunk with 50 good forearm lines (vectorised path) or alone."""
    p = LineParser()
    p.feed(GOOD_UA)
    fa = format_lines("FA", None, 1.0 + np.arange(50) * 0.01, np.ones((50, 3)), np.ones((50, 3)))
    b = p.feed((fa if bulk else b"") + line + b"UA,9,3.0,1,2,3,0,0,1\n")
    assert len(b.malformed) == 1
    m = b.malformed[0]
    assert m.reason == reason
    assert word in m.message
    assert m.line_no == 2 + (50 if bulk else 0)
    assert m.excerpt == repr(line.rstrip(b"\n")[:48])[2:-1]
    assert b.upper_arm.t_s.tolist() == [3.0]
    assert b.forearm.n_samples == (50 if bulk else 0)
    s = b.stats
    assert s.malformed[reason] == 1 and s.n_malformed == 1 and s.examples[reason] == (m,)
    assert s.lines == s.lines_ok + s.comments + s.blank + s.n_malformed


def test_too_long_line_is_skipped_to_its_newline_whole_or_in_pieces():
    long_line = b"UA,1,1.0," + b"1" * 3000 + b",2,3,0,0,1\n"
    stream = long_line + GOOD_UA.replace(b"1.0", b"2.0")
    whole = LineParser().feed(stream)
    pieces = feed_chunks(LineParser(), stream, list(range(0, len(stream), 100)))
    for batches in ([whole], pieces):
        bad = [m for b in batches for m in b.malformed]
        assert [(m.reason, m.line_no) for m in bad] == [("too_long", 1)]
        assert bad[0].excerpt.endswith("…")
        assert batches[-1].stats.samples["upper_arm"] == 1 and batches[-1].stats.lines == 2
        assert b"".join(b.raw for b in batches) == stream
    # without any newline, memory stays bounded
    p = LineParser(max_line_bytes=100)
    for _ in range(100):
        p.feed(b"x" * 64)
    assert p.pending_bytes <= 100 and p.stats.malformed["too_long"] == 1


def test_flush_drops_the_partial_line():
    p = LineParser()
    b = p.feed(GOOD_UA + b"FA,7,1.0,1,2")
    assert b.n_lines == 1 and b.raw == GOOD_UA and p.pending_bytes == len(b"FA,7,1.0,1,2")
    f = p.flush()
    assert f.raw == b"FA,7,1.0,1,2" and f.n_lines == 1 and f.n_samples == 0
    assert [(m.reason, m.line_no, m.excerpt) for m in f.malformed] == [("truncated_by_disconnect", 2, "FA,7,1.0,1,2")]
    assert p.flush().malformed == () and p.stats.lines == 2


def test_after_a_break_the_stream_goes_on_or_the_device_clock_restarts():
    """What a reconnect means to the parser: flush drops the partial line, the references stay (a gap over
    the break is lost samples); a sensor whose first line after the break goes back in time restarted."""
    p = LineParser()
    p.feed(b"UA,1,0.001,1,2,3,4,5,6\nUA,2,0.002,1,2,3,4,5,6\nFA,1,0.002,1,2,3,4,5,6\nUA,3,0.0")
    p.flush()
    b = p.feed(b"UA,6,0.006,1,2,3,4,5,6\nFA,0,0.000,1,2,3,4,5,6\nFA,1,0.001,1,2,3,4,5,6\n")
    assert b.malformed == () and b.upper_arm.seq.tolist() == [6] and b.forearm.seq.tolist() == [0, 1]
    s = b.stats
    assert s.lost_samples == {"upper_arm": 3, "forearm": 0}  # 3, 4, 5 never came
    assert s.clock_restarts == {"upper_arm": 0, "forearm": 1} and s.seq_resets == {"upper_arm": 0, "forearm": 0}
    # only the first line after a break may restart the clock; without a break, back in time is an error
    b = p.feed(b"FA,0,0.000,1,2,3,4,5,6\nUA,0,0.000,1,2,3,4,5,6\n")
    assert [m.reason for m in b.malformed] == ["time_backwards", "time_backwards"]
    assert p.stats.clock_restarts == {"upper_arm": 0, "forearm": 1}


def test_line_length_limit_excludes_the_line_end():
    for end in (b"\n", b"\r\n"):
        for length, too_long in ((100, 0), (101, 1)):
            line = b"#" + b"x" * (length - 1) + end
            whole = LineParser(max_line_bytes=100)
            whole.feed(line)
            pieces = LineParser(max_line_bytes=100)
            for i in range(len(line)):
                pieces.feed(line[i:i + 1])
            for p in (whole, pieces):
                assert p.stats.malformed["too_long"] == too_long and p.stats.comments == 1 - too_long
                assert p.stats.lines == 1


@st.composite
def noisy_stream(draw):
    """Good lines (in time order per sensor) mixed with every kind of bad line, comments and blank lines."""
    kinds = draw(st.lists(st.sampled_from(["ua", "fa", "bad", "comment", "blank", "crlf"]), max_size=60))
    t = {"ua": 0.0, "fa": 0.0}
    seq = {"ua": 0, "fa": 0}
    out = []
    for k in kinds:
        if k in t:
            t[k] += draw(st.floats(-0.01, 0.1))  # sometimes backwards
            seq[k] += draw(st.integers(-2, 3))  # sometimes gaps, repeats, resets
            mag = (1, 2, 3) if k == "fa" and draw(st.integers(0, 9)) else None  # forearm mostly with mag
            out.append(format_line(k.upper(), max(seq[k], 0), t[k], (1, 2, 3), (0, 0, 1), mag))
        elif k == "bad":
            out.append(draw(st.sampled_from([line for line, _, _ in MALFORMED])))
        elif k == "comment":
            out.append(b"# note, with, commas\n")
        elif k == "blank":
            out.append(b"\n")
        else:
            out.append(format_line("ua", None, t["ua"] + 0.5, (1, 2, 3), (0, 0, 1)).replace(b"\n", b"\r\n"))
    tail = draw(st.binary(max_size=20).filter(lambda x: b"\n" not in x))
    return b"".join(out) + tail


@HYP
@given(stream=noisy_stream(), data=st.data())
def test_chunking_never_changes_the_result(stream, data):
    """Whole, in random pieces, or byte by byte: the same samples, rejections, stats and raw bytes."""
    whole = [LineParser().feed(stream)]
    cuts = data.draw(st.lists(st.integers(0, len(stream)), max_size=40))
    parser = LineParser()
    pieces = feed_chunks(parser, stream, cuts) or [parser.feed(b"")]
    assert_same_result(whole, pieces)
    s = pieces[-1].stats
    assert s.lines == s.lines_ok + s.comments + s.blank + s.n_malformed
    assert s.lines == stream.count(b"\n")
    for sensor in SENSORS:
        t = joined(pieces, sensor)["t_s"]
        assert np.all(np.diff(t) > 0)


def test_byte_by_byte():
    stream = b"".join(format_line("UA", i, i * 0.001, (1, 2, 3), (0, 0, 1)) for i in range(20)) + b"UA,5,x\n"
    a = [LineParser().feed(stream)]
    p = LineParser()
    b = [p.feed(stream[i:i + 1]) for i in range(len(stream))]
    assert_same_result(a, b)


@settings(max_examples=200, deadline=None)
@given(chunks=st.lists(st.binary(max_size=200), max_size=20))
def test_arbitrary_bytes_never_raise(chunks):
    p = LineParser(max_line_bytes=150)
    batches = [p.feed(c) for c in chunks] + [p.flush()]
    s = batches[-1].stats
    assert s.lines == s.lines_ok + s.comments + s.blank + s.n_malformed
    assert b"".join(b.raw for b in batches) == b"".join(chunks)
    assert set(s.malformed) == set(REASONS)


# ---------------------------------------------------------------------------------------- sequence gaps

def seq_stream(seqs: list[int | None], sensor: str = "UA") -> bytes:
    return b"".join(format_line(sensor, s, 0.001 * (i + 1), (0, 0, 0), (0, 0, 1)) for i, s in enumerate(seqs))


@pytest.mark.parametrize("seqs,lost,resets", [
    ([0, 1, 2, 3], 0, 0),
    ([0, 1, 2, 5], 2, 0),
    ([10, 20], 9, 0),
    ([65534, 65535, 0, 1], 0, 0),            # 16-bit wrap
    ([65533, 2], 4, 0),                      # wrap with 65534, 65535, 0, 1 lost
    ([65535, 65536, 65537], 0, 0),           # a 32-bit counter passing 2^16
    ([70000, 70001, 3], 0, 1),                # once above 2^16 it is 32-bit: 70001 → 3 is a reset
    ([4294967294, 4294967295, 0, 1], 0, 0),  # 32-bit wrap
    ([4294967295, 3], 3, 0),
    ([5000, 0, 1], 0, 1),                    # counter reset (small step back), nothing lost
    ([5, 5, 6], 0, 1),                       # repeated number
    ([40000, 1], 65536 - 40000 + 1 - 1, 0),  # 16-bit, more than half the range back: read as a wrap
    ([1, None, 5], 0, 0),                    # only neighbours that both carry a seq are compared
    ([None, None], 0, 0),
])
@pytest.mark.parametrize("one_by_one", [False, True])
def test_sequence_gaps(seqs, lost, resets, one_by_one):
    stream = seq_stream(seqs)
    p = LineParser()
    if one_by_one:
        for line in stream.splitlines(keepends=True):
            p.feed(line)
    else:
        p.feed(stream)
    s = p.stats
    assert s.lost_samples == {"upper_arm": lost, "forearm": 0}
    assert s.seq_resets == {"upper_arm": resets, "forearm": 0}
    assert s.n_malformed == 0


def test_sequence_counters_are_per_sensor_and_a_corrupt_line_is_also_a_lost_sample():
    stream = (seq_stream([0, 1, 2], "UA") + seq_stream([100, 101], "FA")
              + b"UA,3,0.0035,1,2,x,0,0,1\n" + format_line("UA", 4, 0.004, (0, 0, 0), (0, 0, 1)))
    s = one(stream).stats
    assert s.lost_samples == {"upper_arm": 1, "forearm": 0}
    assert s.malformed["not_a_number"] == 1


@HYP
@given(start=st.integers(0, 2**32 - 1), n=st.integers(2, 300), bits=st.sampled_from([16, 32]),
       drop=st.sets(st.integers(1, 298), max_size=40), data=st.data())
def test_gaps_counted_exactly_across_wraps(start, n, bits, drop, data):
    modulus = 2**bits
    start %= modulus
    keep = [i for i in range(n) if i not in drop or i == n - 1]
    if bits == 32 and start + n <= 0xFFFF:  # a 32-bit counter that never passed 2^16 looks 16-bit
        start += 0x10000
    seqs = [int((start + i) % modulus) for i in keep]
    stream = seq_stream(seqs)
    cuts = data.draw(st.lists(st.integers(0, len(stream)), max_size=10))
    p = LineParser()
    feed_chunks(p, stream, cuts)
    assert p.stats.lost_samples["upper_arm"] == n - len(keep)
    assert p.stats.seq_resets["upper_arm"] == 0


# ------------------------------------------------------------------------------------------------ writer

def test_format_line_matches_format_lines_and_the_doc_example():
    line = format_line("upper_arm", 17, 1.25, (90, -180, 0.5), (0, 0, 1), (20.5, -3, 40))
    assert line == b"upper_arm,17,1.250000,90,-180,0.5,0,0,1,20.5,-3,40\n"
    assert format_line("FA", None, 0.001, (1, 2, 3), (0.1, 0.2, 0.3)) == b"FA,,0.001000,1,2,3,0.1,0.2,0.3\n"
    many = format_lines("FA", np.array([1, 2]), np.array([0.5, 0.75]), np.ones((2, 3)), np.zeros((2, 3)))
    assert many == b"FA,1,0.500000,1,1,1,0,0,0\nFA,2,0.750000,1,1,1,0,0,0\n"
    assert format_lines("UA", None, np.empty(0), np.empty((0, 3)), np.empty((0, 3))) == b""


@pytest.mark.parametrize("kwargs,match", [
    (dict(sensor="wrist"), "unknown sensor"),
    (dict(sensor=" UA"), "unknown sensor"),
    (dict(gyr_dps=(np.nan, 0, 0)), "non-finite"),
    (dict(acc_g=(0, np.inf, 0)), "non-finite"),
    (dict(seq=-1), "seq"),
    (dict(seq=2**32), "seq"),
    (dict(gyr_dps=(1, 2)), "shape"),
])
def test_format_line_refuses_what_could_not_be_read_back(kwargs, match):
    args = dict(sensor="UA", seq=1, t_s=0.0, gyr_dps=(0, 0, 0), acc_g=(0, 0, 1), mag_ut=None) | kwargs
    with pytest.raises(ValueError, match=match):
        format_line(**args)


def test_recording_to_lines_interleaves_in_time_and_numbers_the_grid():
    """Two sensors on one 100 Hz clock with samples dropped: upper arm first at equal times, seq = grid index
    (so drops are gaps), and the parser gives back both recordings."""
    rng = np.random.default_rng(0)
    n = 12_000  # more than one formatting block
    keep_u = np.setdiff1d(np.arange(n), [5, 6, 7, 9000])
    keep_f = np.setdiff1d(np.arange(n), [100])
    t = np.arange(n) / 100.0
    recs = [ImuRecording(t[k], rng.normal(0, 3, (k.size, 3)), rng.normal(0, 20, (k.size, 3)),
                         rng.normal(0, 40, (k.size, 3))) for k in (keep_u, keep_f)]
    lines = list(recording_to_lines(*recs, block_samples=5000))
    assert len(lines) == keep_u.size + keep_f.size
    times = [float(line.split(b",")[2]) for line in lines]
    assert times == sorted(times)
    assert lines[0].startswith(b"upper_arm,0,") and lines[1].startswith(b"forearm,0,")
    b = LineParser().feed(b"".join(lines))
    for rec, samples, keep in zip(recs, (b.upper_arm, b.forearm), (keep_u, keep_f)):
        np.testing.assert_array_equal(samples.seq, keep)
        np.testing.assert_allclose(samples.t_s, rec.t_s, atol=1e-9, rtol=0)
        np.testing.assert_allclose(samples.gyr_rps, rec.gyr_rps, rtol=6e-7, atol=1e-300)
        np.testing.assert_allclose(samples.acc_mps2, rec.acc_mps2, rtol=6e-7, atol=1e-300)
        np.testing.assert_allclose(samples.mag_ut, rec.mag_ut, rtol=6e-7, atol=1e-300)
    assert b.stats.lost_samples == {"upper_arm": 4, "forearm": 1}
    no_seq = next(recording_to_lines(*recs, seq_modulus=None))
    assert no_seq.startswith(b"upper_arm,,0.000000,")


def test_inputs_are_not_modified():
    t = np.array([0.1, 0.2])
    gyr = np.ones((2, 3))
    before = (t.copy(), gyr.copy())
    data = bytearray(format_lines("UA", None, t, gyr, gyr))
    snapshot = bytes(data)
    LineParser().feed(data)
    assert bytes(data) == snapshot
    np.testing.assert_array_equal(t, before[0])
    np.testing.assert_array_equal(gyr, before[1])


# ------------------------------------------------------------------------------------------- the doc

DOC = Path(__file__).resolve().parents[2] / "docs" / "live_protocol.md"


def test_the_protocol_doc_examples_parse_and_its_gap_table_holds():
    text = DOC.read_text(encoding="utf-8")
    blocks = re.findall(r"```\n(.*?)```", text, flags=re.S)
    examples = [b for b in blocks if re.match(r"(#|upper_arm|UA)", b)]
    assert len(examples) == 2
    for block in examples:
        b = LineParser().feed(block.encode())
        assert b.stats.n_malformed == 0 and b.upper_arm.n_samples >= 1 and b.forearm.n_samples >= 1
    rows = re.findall(r"^\| (\d+) → (\d+) \| (\d+) \|", text, flags=re.M)
    assert len(rows) == 8
    for p_seq, s_seq, lost in rows:
        p = LineParser()
        p.feed(seq_stream([int(p_seq), int(s_seq)]))
        assert p.stats.lost_samples["upper_arm"] == int(lost), (p_seq, s_seq)
    # the C example writes what format_line writes
    assert '"%s,%lu,%.6f,' + ",".join(["%.7g"] * 9) + '\\n"' in text
    for reason in REASONS:
        assert f"| `{reason}` |" in text
