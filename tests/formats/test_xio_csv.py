"""x-io CSV reader/writer: the vendor sample, exact parsing, round trips, and every rejected input."""

from __future__ import annotations

import csv
import math
import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from throwlab.formats import InputError, XIO_COLUMNS, format_xio_csv, read_xio_csv, write_xio_csv
from throwlab.motion.recording import STANDARD_GRAVITY_MPS2, ImuRecording

DEG = math.pi / 180.0


# ------------------------------------------------------------------------------------------ real sample


def test_real_sample_parses(xio_sample):
    """x-io's own Fusion example: 13,514 rows of a sensor at rest then moved, ~99.2 Hz, with magnetometer."""
    rec = read_xio_csv(xio_sample)
    assert rec.n_samples == 13514
    assert rec.has_mag
    assert rec.fs_hz == pytest.approx(99.2, abs=0.05)
    assert float(np.median(np.diff(rec.t_s))) == pytest.approx(0.010079, abs=2e-6)
    for a in (rec.t_s, rec.gyr_rps, rec.acc_mps2, rec.mag_ut):
        assert a.dtype == np.float64
    # First row: 0,0.01644619,-0.1517251,0.1080897,0.001015204,-0.02045836,0.9970807,15.3017,0.4328527,-41.06483
    assert rec.t_s[0] == 0.0
    np.testing.assert_allclose(rec.gyr_rps[0], np.array([0.01644619, -0.1517251, 0.1080897]) * DEG, rtol=1e-15)
    np.testing.assert_allclose(rec.acc_mps2[0], np.array([0.001015204, -0.02045836, 0.9970807]) * 9.80665,
                               rtol=1e-15)
    np.testing.assert_array_equal(rec.mag_ut[0], [15.3017, 0.4328527, -41.06483])
    # Last row: 135.326642,-0.2306165,0.03039645,0.05691325,0.002453115,-0.02193102,0.9926912,15.30037,...
    assert rec.t_s[-1] == 135.326642
    assert rec.gyr_rps[-1, 0] == pytest.approx(-0.2306165 * DEG, rel=1e-15)
    # At rest the accelerometer reads about +1 g up.
    assert np.linalg.norm(rec.acc_mps2[0]) == pytest.approx(STANDARD_GRAVITY_MPS2, rel=0.01)


def test_real_sample_matches_python_float_exactly(xio_sample):
    """Every cell of the sample equals Python's float() of its text (the vectorised parser is exact)."""
    with open(xio_sample, newline="") as fh:
        rows = list(csv.reader(fh))[1:]
    ref = np.array([[float(c) for c in r] for r in rows])
    rec = read_xio_csv(xio_sample.read_bytes(), name="sensor_data.csv")
    np.testing.assert_array_equal(rec.t_s, ref[:, 0])
    np.testing.assert_array_equal(rec.gyr_rps, ref[:, 1:4] * (np.pi / 180.0))
    np.testing.assert_array_equal(rec.acc_mps2, ref[:, 4:7] * STANDARD_GRAVITY_MPS2)
    np.testing.assert_array_equal(rec.mag_ut, ref[:, 7:10])


# ------------------------------------------------------------------------------------- exact conversion

# Every text within ±1e4, the plausible range of every sensor column (larger values are refused:
# test_values_outside_the_plausible_range_are_refused).
LIM = 1e4
number_texts = st.one_of(
    st.floats(min_value=-LIM, max_value=LIM, width=64).map(repr),
    st.floats(min_value=-LIM, max_value=LIM, width=32).map(lambda x: f"{x:.9g}"),
    st.floats(min_value=-LIM, max_value=LIM).map(lambda x: f"{x:.7f}"),
    st.floats(min_value=-LIM, max_value=LIM).map(lambda x: f"{x:E}"),
    st.floats(min_value=-LIM, max_value=LIM).map(lambda x: f"{x:+.3e}"),
    st.integers(min_value=-10**4, max_value=10**4).map(str),
    st.builds(lambda i, f: f"{i}.{f}", st.integers(0, 9999), st.integers(0, 10**12)),
    st.builds(lambda f, e: f".{f}e{e}", st.integers(0, 10**6), st.integers(-330, -3)),
    st.sampled_from(["5.", ".5", "-.5", "+5", "-0", "0.000", "1e4", "1E+04", "7e-400", "00012.5000",
                     "000000000000000001234", "0.12345678901234567890123", "4.9e-324", "1.5e-300"]),
).filter(lambda text: abs(float(text)) <= LIM)  # %E / %+.3e may round up just past the limit


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(*([number_texts] * 9)), min_size=1, max_size=25))
def test_cells_parse_exactly_like_python_float(rows):
    lines = [",".join([f"{i}.5", *cells]) for i, cells in enumerate(rows)]
    text = ("\n".join([",".join(XIO_COLUMNS), *lines]) + "\n").encode()
    rec = read_xio_csv(text, name="t.csv")
    ref = np.array([[float(c) for c in cells] for cells in rows])
    np.testing.assert_array_equal(rec.gyr_rps, ref[:, 0:3] * (np.pi / 180.0))
    np.testing.assert_array_equal(rec.acc_mps2, ref[:, 3:6] * STANDARD_GRAVITY_MPS2)
    np.testing.assert_array_equal(rec.mag_ut, ref[:, 6:9])
    np.testing.assert_array_equal(rec.t_s, np.arange(len(rows)) + 0.5)


def test_many_chunks_parse_exactly(h):
    """A file of several MB goes through the chunked fast path; compare to the per-cell reference."""
    rng = np.random.default_rng(7)
    n = 40_000
    vals = rng.normal(0, 1, (n, 9)) * 10.0 ** rng.integers(-6, 4, (n, 9))
    lines = [f"{i * 0.001:.7f}," + ",".join(f"{v:.9g}" for v in row) for i, row in enumerate(vals)]
    rec = read_xio_csv(("\n".join([h.HEADER_MAG, *lines])).encode(), name="big.csv")
    ref = np.array([[float(c) for c in line.split(",")] for line in lines])
    assert rec.n_samples == n
    np.testing.assert_array_equal(rec.mag_ut, ref[:, 7:10])
    np.testing.assert_array_equal(rec.t_s, ref[:, 0])


# ----------------------------------------------------------------------------------------- round trips

finite32 = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, width=32)  # within every sensor's range


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 60), mag=st.booleans(), fs_hz=st.sampled_from([50.0, 99.2, 1000.0, 2000.0]),
       t0_s=st.floats(0, 5000), data=st.data())
def test_write_read_round_trip(n, mag, fs_hz, t0_s, data):
    vals = np.array(data.draw(st.lists(finite32, min_size=n * 9, max_size=n * 9)), dtype=np.float64).reshape(n, 9)
    t_s = t0_s + np.arange(n) / fs_hz
    rec = ImuRecording(t_s, vals[:, 0:3] * DEG, vals[:, 3:6] * STANDARD_GRAVITY_MPS2,
                       vals[:, 6:9] if mag else None)
    back = read_xio_csv(format_xio_csv(rec).encode(), name="rt.csv")
    assert back.n_samples == n and back.has_mag == mag
    np.testing.assert_allclose(back.t_s, rec.t_s, rtol=0, atol=5.1e-8)
    assert np.all(np.diff(back.t_s) > 0)
    # %.9g in file units round-trips float32 exactly (and float64 to ~5e-9 relative).
    f32 = np.float32
    np.testing.assert_array_equal((back.gyr_rps / DEG).astype(f32), vals[:, 0:3].astype(f32))
    np.testing.assert_array_equal((back.acc_mps2 / STANDARD_GRAVITY_MPS2).astype(f32), vals[:, 3:6].astype(f32))
    np.testing.assert_allclose(back.gyr_rps, rec.gyr_rps, rtol=1e-8, atol=1e-300)
    np.testing.assert_allclose(back.acc_mps2, rec.acc_mps2, rtol=1e-8, atol=1e-300)
    if mag:
        np.testing.assert_array_equal(back.mag_ut.astype(f32), vals[:, 6:9].astype(f32))
        np.testing.assert_allclose(back.mag_ut, rec.mag_ut, rtol=1e-8, atol=1e-300)


def test_write_to_file_and_header_without_mag(tmp_path, h):
    rec = h.make_imu(20, mag=False)
    p = tmp_path / "fore.csv"
    write_xio_csv(rec, p)
    raw = p.read_bytes()
    assert raw.split(b"\n", 1)[0].decode() == h.HEADER_NO_MAG
    assert b"\r" not in raw and raw.endswith(b"\n")
    back = read_xio_csv(p)
    assert not back.has_mag
    h.assert_same_imu(rec, back, rtol=1e-8, atol_t_s=1e-9)


def test_writer_keeps_fast_timestamps_strictly_increasing():
    n = 1000
    for dt_s, decimals in ((1 / 2000, 7), (1.05e-6, 9)):
        t_s = 1234.0 + np.arange(n) * dt_s
        rec = ImuRecording(t_s, np.zeros((n, 3)), np.zeros((n, 3)))
        text = format_xio_csv(rec)
        first_time = text.split("\n")[1].split(",")[0]
        assert len(first_time.split(".")[1]) == decimals
        back = read_xio_csv(text.encode(), name="fast.csv")
        assert np.all(np.diff(back.t_s) >= 1e-6)


def test_writer_refuses_what_it_could_not_read_back():
    t_s = np.arange(3) * 0.01
    with pytest.raises(ValueError, match="non-finite"):
        format_xio_csv(ImuRecording(t_s, np.full((3, 3), np.nan), np.zeros((3, 3))))
    with pytest.raises(ValueError, match="strictly increasing"):
        format_xio_csv(ImuRecording(np.array([0.0, 0.0, 1.0]), np.zeros((3, 3)), np.zeros((3, 3))))
    with pytest.raises(ValueError, match="closer than 1 µs"):
        format_xio_csv(ImuRecording(np.arange(3) * 2e-9, np.zeros((3, 3)), np.zeros((3, 3))))
    with pytest.raises(ValueError, match="Gyroscope Y"):
        format_xio_csv(ImuRecording(t_s, np.array([[0, 0, 0], [0, 1e300, 0], [0, 0, 0]]), np.zeros((3, 3))))


def test_reader_does_not_share_memory_between_outputs(h):
    rec = read_xio_csv(h.csv_text(h.csv_rows(4)), name="a.csv")
    arrays = [rec.t_s, rec.gyr_rps, rec.acc_mps2, rec.mag_ut]
    for i, a in enumerate(arrays):
        assert a.flags.c_contiguous and a.flags.writeable
        for b in arrays[i + 1:]:
            assert not np.shares_memory(a, b)


# ------------------------------------------------------------------------------------------- tolerated


def test_tolerates_bom_crlf_whitespace_and_trailing_blank_lines(h):
    clean = read_xio_csv(h.csv_text(h.csv_rows(6)), name="c.csv")
    rows = h.csv_rows(6)
    spaced = [" " + ",\t".join(f" {c}  " for c in r.split(",")) + " " for r in rows]
    variants = {
        "bom": b"\xef\xbb\xbf" + h.csv_text(rows),
        "crlf": h.csv_text(rows).replace(b"\n", b"\r\n"),
        "no final newline": h.csv_text(rows).rstrip(b"\n"),
        "blank trailing lines": h.csv_text(rows) + b"\n\n  \n\t\n",
        "spaces": ("\n".join([" " + h.HEADER_MAG.replace(",", " , "), *spaced]) + "\n").encode(),
        "everything": b"\xef\xbb\xbf" + ("\r\n".join([h.HEADER_MAG, *spaced]) + "\r\n\r\n").encode(),
    }
    for what, content in variants.items():
        rec = read_xio_csv(content, name="v.csv")
        h.assert_same_imu(clean, rec)  # exact
        assert rec.n_samples == 6, what


def test_gaps_in_time_are_accepted(h):
    rows = h.csv_rows(5)
    del rows[2]  # a dropped sample
    rec = read_xio_csv(h.csv_text(rows), name="gap.csv")
    np.testing.assert_allclose(np.diff(rec.t_s), [0.01, 0.02, 0.01], atol=1e-12)


def test_name_defaults_to_basename_and_missing_file(tmp_path):
    p = tmp_path / "upper_arm.csv"
    p.write_bytes(b"")
    with pytest.raises(InputError) as ei:
        read_xio_csv(p)
    assert ei.value.file == "upper_arm.csv"
    with pytest.raises(InputError, match="file not found") as ei:
        read_xio_csv(tmp_path / "nope.csv")
    assert ei.value.file == "nope.csv"


# ------------------------------------------------------------------------------------------- rejected


def _err(content: bytes, name: str = "upper_arm.csv") -> InputError:
    with pytest.raises(InputError) as ei:
        read_xio_csv(content, name=name)
    return ei.value


def test_message_format():
    e = InputError("upper_arm.csv", "not a number: 'abc'", line=12, field="Gyroscope Y (deg/s)")
    assert str(e) == "upper_arm.csv, line 12, column \"Gyroscope Y (deg/s)\": not a number: 'abc'"
    assert str(InputError("session.json", "must be a number", field="athlete.upper_arm.mass_kg")) == (
        'session.json, field "athlete.upper_arm.mass_kg": must be a number')
    assert str(InputError("x.zip", "no such folder or zip file")) == "x.zip: no such folder or zip file"
    assert isinstance(e, ValueError)
    back = pickle.loads(pickle.dumps(e))
    assert (back.file, back.line, back.field, back.reason, str(back)) == (e.file, 12, e.field, e.reason, str(e))


def test_not_a_number_names_line_and_column(h):
    rows = h.csv_rows(20)
    cells = rows[10].split(",")
    cells[2] = "abc"
    rows[10] = ",".join(cells)
    e = _err(h.csv_text(rows))
    assert str(e) == "upper_arm.csv, line 12, column \"Gyroscope Y (deg/s)\": not a number: 'abc'"
    assert (e.file, e.line, e.field) == ("upper_arm.csv", 12, "Gyroscope Y (deg/s)")


@pytest.mark.parametrize("cell, reason", [
    ("", "empty cell"),
    ("nan", "not a finite number: 'nan'"),
    ("NaN", "not a finite number: 'NaN'"),
    ("-inf", "not a finite number: '-inf'"),
    ("1e400", "not a finite number: '1e400'"),
    ("1_000", "not a number: '1_000'"),
    ("1.2.3", "not a number: '1.2.3'"),
    ("1e", "not a number: '1e'"),
    ("--1", "not a number: '--1'"),
    ("1 2", "not a number: '1 2'"),
    ("0x10", "not a number: '0x10'"),
    ("١٢", "not a number"),
])
def test_bad_cells(h, cell, reason):
    rows = h.csv_rows(8)
    cells = rows[5].split(",")
    cells[7] = cell
    rows[5] = ",".join(cells)
    e = _err(h.csv_text(rows), name="forearm.csv")
    assert (e.file, e.line, e.field) == ("forearm.csv", 7, "Magnetometer X (uT)")
    assert reason in e.reason


def test_wrong_number_of_fields(h):
    rows = h.csv_rows(8)
    rows[3] += ",1.0"
    e = _err(h.csv_text(rows))
    assert (e.line, e.field) == (5, None)
    assert "11 values" in e.reason and "10 columns" in e.reason
    rows = h.csv_rows(8, mag=False)
    rows[6] = rows[6].rsplit(",", 1)[0]
    e = _err(h.csv_text(rows, header=h.HEADER_NO_MAG))
    assert e.line == 8 and "6 values" in e.reason and "7 columns" in e.reason


def test_blank_line_inside_data(h):
    rows = h.csv_rows(8)
    rows.insert(4, "")
    e = _err(h.csv_text(rows))
    assert e.line == 6 and "empty line" in e.reason


def test_duplicate_and_backwards_time(h):
    rows = h.csv_rows(10)
    rows[6] = rows[5].split(",")[0] + "," + rows[6].split(",", 1)[1]
    e = _err(h.csv_text(rows))
    assert (e.line, e.field) == (8, "Time (s)")
    assert "duplicate time 0.0500000 s" in e.reason and "line 7" in e.reason

    rows = h.csv_rows(10)
    rows[6] = "0.0100000," + rows[6].split(",", 1)[1]
    e = _err(h.csv_text(rows))
    assert (e.line, e.field) == (8, "Time (s)")
    assert "time goes backwards: 0.0100000 s comes after 0.0500000 s on line 7" in e.reason


def test_errors_deep_in_a_long_file_name_the_right_line(h):
    """Problems after several fast-path chunks (≈1 MB each) still name the right line."""
    rows = h.csv_rows(40_000)
    bad = list(rows)
    bad[31_234] = bad[31_234].replace(",", ",x", 1)
    e = _err(h.csv_text(bad))
    assert (e.line, e.field) == (31_236, "Gyroscope X (deg/s)")
    bad = list(rows)
    bad[25_000] = bad[24_999].split(",")[0] + "," + bad[25_000].split(",", 1)[1]
    e = _err(h.csv_text(bad))
    assert e.line == 25_002 and "duplicate" in e.reason
    bad = list(rows)
    bad[39_999] = bad[39_999].rsplit(",", 1)[0] + ",1e999"
    e = _err(h.csv_text(bad))
    assert (e.line, e.field) == (40_001, "Magnetometer Z (uT)")
    # The earliest problem wins even when a later chunk has another one.
    bad = list(rows)
    bad[20_000] = bad[19_999].split(",")[0] + "," + bad[20_000].split(",", 1)[1]
    bad[35_000] = "garbage"
    assert _err(h.csv_text(bad)).line == 20_002


def test_empty_file_and_header_only(h):
    for content in (b"", b"\n\n", b"\xef\xbb\xbf", b"   \r\n"):
        e = _err(content)
        assert "empty" in e.reason and e.line is None
    for content in (h.HEADER_MAG.encode(), (h.HEADER_MAG + "\r\n\r\n").encode()):
        e = _err(content)
        assert "no samples" in e.reason


def _header_err(columns: list[str]) -> InputError:
    return _err(("\n".join([",".join(columns), "0,1,2,3,4,5,6,7,8,9"]) + "\n").encode())


def test_header_wrong_unit():
    cols = list(XIO_COLUMNS)
    cols[1] = "Gyroscope X (rad/s)"
    e = _header_err(cols)
    assert (e.line, e.field) == (1, "Gyroscope X (rad/s)")
    assert e.reason == "the unit is rad/s, expected deg/s"
    cols = list(XIO_COLUMNS)
    cols[5] = "Accelerometer Y (m/s^2)"
    assert _header_err(cols).reason == "the unit is m/s^2, expected g"


def test_header_missing_column():
    cols = [c for c in XIO_COLUMNS if c != "Gyroscope Y (deg/s)"]
    e = _header_err(cols)
    assert (e.line, e.field) == (1, "Gyroscope Y (deg/s)") and "missing column" in e.reason
    cols = list(XIO_COLUMNS[:-1])  # only two magnetometer columns
    e = _header_err(cols)
    assert e.field == "Magnetometer Z (uT)" and "all three" in e.reason


def test_header_unknown_extra_duplicate_reordered():
    e = _header_err([*XIO_COLUMNS, "Temperature (degC)"])
    assert (e.line, e.field) == (1, "Temperature (degC)") and "unknown column" in e.reason
    e = _header_err([*XIO_COLUMNS[:3], "Gyroscop Z (deg/s)", *XIO_COLUMNS[4:]])
    assert 'did you mean "Gyroscope Z (deg/s)"' in e.reason
    e = _header_err([*XIO_COLUMNS, "Gyroscope X (deg/s)"])
    assert e.field == "Gyroscope X (deg/s)" and "twice (columns 2 and 11)" in e.reason
    cols = list(XIO_COLUMNS)
    cols[1], cols[2] = cols[2], cols[1]
    e = _header_err(cols)
    assert e.line == 1 and "wrong order" in e.reason
    e = _header_err([*XIO_COLUMNS, ""])
    assert "column 11 has no name" in e.reason
    e = _header_err(["time (s)", *XIO_COLUMNS[1:]])
    assert e.field == "time (s)" and 'exactly "Time (s)"' in e.reason


def test_header_missing_or_foreign(h):
    e = _err(("\n".join(h.csv_rows(3)) + "\n").encode())
    assert e.line == 1 and "header line is missing" in e.reason
    e = _err((h.HEADER_MAG.replace(",", ";") + "\n0;1;2;3;4;5;6;7;8;9\n").encode())
    assert "semicolons" in e.reason
    e = _err(h.csv_text(h.csv_rows(3)).decode().encode("utf-16"))
    assert "UTF-16" in e.reason
