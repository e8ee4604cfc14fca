"""Session bundles: folder and zip, raw files kept verbatim, cross-file checks, session.json."""

from __future__ import annotations

import dataclasses
import json
import zipfile

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from throwlab.formats import (
    InputError,
    SessionBundle,
    athlete_from_json,
    athlete_to_json,
    format_xio_csv,
    load_bundle,
    parse_session_json,
    write_bundle,
)
from throwlab.motion.anthropometry import (
    DE_LEVA_1996,
    FOREARM_DEFAULTS,
    UPPER_ARM_DEFAULTS,
    Athlete,
    SegmentGiven,
    SegmentParams,
    build_athlete,
    length_from_height,
    segment_params,
)
from throwlab.motion.recording import ArmRecording, ImuRecording

SPEC_ATHLETE = {
    "body_mass_kg": 80,
    "handedness": "right",
    "upper_arm": {"length_m": 0.30, "mass_kg": 2.2, "com_from_proximal_m": 0.13,
                  "inertia_com_kgm2": [0.0132, 0.0132, 0.0019], "sensor_position_m": [0, 0, -0.16]},
    "forearm": {"length_m": 0.27, "mass_kg": 1.7, "com_from_proximal_m": 0.15,
                "inertia_com_kgm2": [0.011, 0.011, 0.0012], "sensor_position_m": [0.01, 0.02, -0.2]},
}


def assert_same_segment(a: SegmentParams, b: SegmentParams) -> None:
    assert (a.length_m, a.mass_kg, a.com_from_proximal_m) == (b.length_m, b.mass_kg, b.com_from_proximal_m)
    np.testing.assert_array_equal(a.inertia_com_kgm2, b.inertia_com_kgm2)
    np.testing.assert_array_equal(a.sensor_position_m, b.sensor_position_m)


def assert_same_athlete(a: Athlete, b: Athlete) -> None:
    assert (a.body_mass_kg, a.handedness) == (b.body_mass_kg, b.handedness)
    assert_same_segment(a.upper_arm, b.upper_arm)
    assert_same_segment(a.forearm, b.forearm)


def write_raw(folder, files: dict[str, bytes]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, content in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(content)


def zip_raw(path, files: dict[str, bytes], prefix: str = "") -> None:
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, content in files.items():
            zf.writestr(prefix + name, content)


def valid_files(h, n: int = 30, mag: bool = True) -> dict[str, bytes]:
    arm = h.make_arm(n, mag=mag)
    return {"upper_arm.csv": format_xio_csv(arm.upper_arm).encode(),
            "forearm.csv": format_xio_csv(arm.forearm).encode()}


def bundle_err(path) -> InputError:
    with pytest.raises(InputError) as ei:
        load_bundle(path)
    return ei.value


# ----------------------------------------------------------------------------------- folder and zip


def test_write_and_load_folder_and_zip(tmp_path, h):
    arm = h.make_arm(40)
    athlete = athlete_from_json(SPEC_ATHLETE)[0]
    write_bundle(tmp_path / "s1", arm, athlete, extra_files={"notes.txt": "bullpen, 20 pitches\n"})
    write_bundle(tmp_path / "s1.zip", arm, athlete, extra_files={"notes.txt": "bullpen, 20 pitches\n"})
    folder = load_bundle(tmp_path / "s1")
    zipped = load_bundle(str(tmp_path / "s1.zip"))
    assert isinstance(folder, SessionBundle)
    assert folder.source == str(tmp_path / "s1") and zipped.source == str(tmp_path / "s1.zip")
    assert set(folder.raw_files) == {"upper_arm.csv", "forearm.csv", "session.json", "notes.txt"}
    assert folder.raw_files == zipped.raw_files
    assert folder.raw_files["notes.txt"] == b"bullpen, 20 pitches\n"
    for b in (folder, zipped):
        h.assert_same_imu(arm.upper_arm, b.recording.upper_arm, rtol=1e-8, atol_t_s=1e-9)
        h.assert_same_imu(arm.forearm, b.recording.forearm, rtol=1e-8, atol_t_s=1e-9)
        assert_same_athlete(b.athlete, athlete)
        assert b.warnings == ()
    np.testing.assert_array_equal(folder.recording.t_s, zipped.recording.t_s)
    with pytest.raises(dataclasses.FrozenInstanceError):
        folder.source = "x"  # type: ignore[misc]


def test_zip_with_one_top_level_folder(tmp_path, h):
    files = valid_files(h)
    files["notes.json"] = b'{"anything": 1}'  # a file the bundle does not know is kept, not read
    zip_raw(tmp_path / "a.zip", files, prefix="session_07/")
    with zipfile.ZipFile(tmp_path / "a.zip", "a") as zf:  # what macOS adds
        zf.writestr("__MACOSX/session_07/._upper_arm.csv", b"\x00\x05junk")
    b = load_bundle(tmp_path / "a.zip")
    assert set(b.raw_files) == {"upper_arm.csv", "forearm.csv", "notes.json"}
    assert b.raw_files["notes.json"] == b'{"anything": 1}'
    assert b.recording.upper_arm.n_samples == 30


def test_raw_files_are_byte_identical(tmp_path, h):
    """Files that the reader normalises (BOM, CRLF, spaces) are still stored exactly as given."""
    files = valid_files(h)
    files["upper_arm.csv"] = b"\xef\xbb\xbf" + files["upper_arm.csv"].replace(b"\n", b"\r\n") + b"\r\n\r\n"
    files["forearm.csv"] = files["forearm.csv"].replace(b",", b", ")
    files["session.json"] = '\ufeff{"athlete": {"body_mass_kg": 81.5, "handedness": "Left"}}'.encode()
    files["sub/truth.json"] = bytes(range(256))
    write_raw(tmp_path / "raw", files)
    zip_raw(tmp_path / "raw.zip", files)
    for path in (tmp_path / "raw", tmp_path / "raw.zip"):
        b = load_bundle(path)
        assert b.raw_files == files
        assert b.athlete.body_mass_kg == 81.5 and b.athlete.handedness == "left"


# ------------------------------------------------------------------------------------- bad bundles


def test_path_problems(tmp_path):
    e = bundle_err(tmp_path / "missing.zip")
    assert e.file == str(tmp_path / "missing.zip") and "no such folder or zip file" in e.reason
    (tmp_path / "notes.txt").write_text("hello")
    assert "neither a folder nor a zip" in bundle_err(tmp_path / "notes.txt").reason
    (tmp_path / "fake.zip").write_text("hello")
    assert "not a valid zip file" in bundle_err(tmp_path / "fake.zip").reason


def test_damaged_zip(tmp_path, h):
    zip_raw(tmp_path / "ok.zip", valid_files(h, n=2000))
    raw = (tmp_path / "ok.zip").read_bytes()
    i = raw.index(b"forearm.csv") + 200  # inside the first compressed member
    (tmp_path / "bad.zip").write_bytes(raw[:i] + bytes(b ^ 0xFF for b in raw[i:i + 50]) + raw[i + 50:])
    e = bundle_err(tmp_path / "bad.zip")
    assert e.file == str(tmp_path / "bad.zip")
    assert "damaged" in e.reason or "cannot be read" in e.reason


def test_missing_required_file_lists_the_contents(tmp_path, h):
    files = valid_files(h)
    del files["forearm.csv"]
    files["Forearm.CSV"] = b"x"
    files["session.json"] = b"{}"
    write_raw(tmp_path / "s", files)
    e = bundle_err(tmp_path / "s")
    assert e.file == "s"
    assert e.reason.startswith("forearm.csv missing from the bundle")
    assert "it contains: Forearm.CSV, session.json, upper_arm.csv" in e.reason
    assert "names must match exactly, found Forearm.CSV" in e.reason
    write_raw(tmp_path / "nested", {"inner/" + k: v for k, v in valid_files(h).items()})
    e = bundle_err(tmp_path / "nested")
    assert "found inner/forearm.csv, inner/upper_arm.csv: the files must be at the top" in e.reason
    zip_raw(tmp_path / "empty.zip", {})
    e = bundle_err(tmp_path / "empty.zip")
    assert "upper_arm.csv and forearm.csv missing" in e.reason and "no files at all" in e.reason


def test_bad_csv_inside_bundle_names_the_file(tmp_path, h):
    files = valid_files(h)
    lines = files["forearm.csv"].decode().split("\n")
    lines[4] = lines[4].replace(",", ",oops", 1)
    files["forearm.csv"] = "\n".join(lines).encode()
    zip_raw(tmp_path / "s.zip", files, prefix="top/")
    e = bundle_err(tmp_path / "s.zip")
    assert (e.file, e.line, e.field) == ("forearm.csv", 5, "Gyroscope X (deg/s)")


def test_sample_counts_differ_a_late_stop_is_trimmed_with_a_warning(tmp_path, h):
    """Different row counts are fine: the upper arm went on 0.05 s after the forearm stopped; it is cut."""
    arm = h.make_arm(30)
    short = arm.forearm.slice(0, 25)
    write_raw(tmp_path / "s", {"upper_arm.csv": format_xio_csv(arm.upper_arm).encode(),
                               "forearm.csv": format_xio_csv(short).encode()})
    b = load_bundle(tmp_path / "s")
    assert b.recording.upper_arm.n_samples == 25
    np.testing.assert_array_equal(b.recording.t_s, arm.upper_arm.t_s[:25])
    np.testing.assert_allclose(b.recording.forearm.gyr_rps, short.gyr_rps, rtol=1e-8)
    assert any("forearm.csv stops 0.05 s before upper_arm.csv: the last 0.05 s of upper_arm.csv (5 samples) "
               "left out" in w for w in b.warnings), b.warnings


def test_clocks_differ(tmp_path, h):
    """A clock that jumps mid-file is not lost samples: refused at the first stamp off the common clock."""
    arm = h.make_arm(30)
    t_fm = arm.forearm.t_s.copy()
    t_fm[17:] += 0.004  # the forearm sensor's clock jumps at row 17 (file line 19)
    fm = ImuRecording(t_fm, arm.forearm.gyr_rps, arm.forearm.acc_mps2, arm.forearm.mag_ut)
    write_raw(tmp_path / "s", {"upper_arm.csv": format_xio_csv(arm.upper_arm).encode(),
                               "forearm.csv": format_xio_csv(fm).encode()})
    e = bundle_err(tmp_path / "s")
    assert (e.file, e.line, e.field) == ("forearm.csv", 19, "Time (s)")
    assert "time 0.174 s does not match upper_arm.csv (nearest 0.17 s)" in e.reason
    assert "12 of its 29 samples in the time both recorded" in e.reason and "one clock" in e.reason


def test_clock_tolerance(tmp_path, h):
    """Differences up to max(1e-6 s, 1e-3 of the median interval) are the same clock (the forearm takes the
    upper arm's stamps); beyond it, stamps that never match are separate clocks: interpolated."""
    arm = h.make_arm(30, fs_hz=100.0)  # tolerance 1e-5 s
    for offset_s, exact in ((9e-6, True), (1.2e-5, False)):
        t_fm = arm.forearm.t_s + offset_s
        fm = ImuRecording(t_fm, arm.forearm.gyr_rps, arm.forearm.acc_mps2, arm.forearm.mag_ut)
        folder = tmp_path / f"s{offset_s}"
        write_raw(folder, {"upper_arm.csv": format_xio_csv(arm.upper_arm).encode(),
                           "forearm.csv": format_xio_csv(fm).encode()})
        b = load_bundle(folder)
        interpolated = [w for w in b.warnings if "separate clocks" in w]
        if exact:
            assert b.recording.upper_arm.n_samples == 30 and not b.warnings
            np.testing.assert_array_equal(b.recording.forearm.t_s, arm.upper_arm.t_s)
            np.testing.assert_allclose(b.recording.forearm.gyr_rps, arm.forearm.gyr_rps, rtol=1e-8)
        else:
            assert interpolated, b.warnings
            # the upper arm's first stamp comes before the forearm's first: nothing to interpolate from
            np.testing.assert_array_equal(b.recording.t_s, arm.upper_arm.t_s[1:])


def test_magnetometer_in_one_file_only(tmp_path, h):
    arm = h.make_arm(20, mag=True)
    no_mag = ImuRecording(arm.forearm.t_s, arm.forearm.gyr_rps, arm.forearm.acc_mps2, None)
    write_raw(tmp_path / "s", {"upper_arm.csv": format_xio_csv(arm.upper_arm).encode(),
                               "forearm.csv": format_xio_csv(no_mag).encode()})
    e = bundle_err(tmp_path / "s")
    assert "upper_arm.csv has magnetometer columns but forearm.csv does not" in e.reason


def test_low_sample_rate_is_not_rejected_here(tmp_path, h):
    write_bundle(tmp_path / "slow.zip", h.make_arm(20, fs_hz=20.0, mag=False))
    b = load_bundle(tmp_path / "slow.zip")
    assert b.recording.upper_arm.fs_hz == pytest.approx(20.0)
    assert not b.recording.has_mag


# ------------------------------------------------------------------------------------- session.json


def load_with_session(tmp_path, h, session: bytes | str) -> SessionBundle:
    files = valid_files(h, n=5)
    files["session.json"] = session.encode() if isinstance(session, str) else session
    folder = tmp_path / "sj"
    write_raw(folder, files)
    return load_bundle(folder)


def session_err(tmp_path, h, session) -> InputError:
    with pytest.raises(InputError) as ei:
        load_with_session(tmp_path, h, session if isinstance(session, (str, bytes)) else json.dumps(session))
    assert ei.value.file == "session.json"
    return ei.value


def test_defaults_without_session_json(tmp_path, h):
    write_raw(tmp_path / "s", valid_files(h, n=5))
    b = load_bundle(tmp_path / "s")
    assert_same_athlete(b.athlete, Athlete())
    for session in ("{}", '{"athlete": {}}', '{"athlete": null}'):
        assert_same_athlete(load_with_session(tmp_path, h, session).athlete, Athlete())


def test_defaults_follow_body_mass_and_given_values(tmp_path, h):
    a = load_with_session(tmp_path, h, '{"athlete": {"body_mass_kg": 90, "upper_arm": {"length_m": 0.32}, '
                                       '"forearm": {"mass_kg": 2.0}}}').athlete
    assert a.body_mass_kg == 90.0 and a.handedness == "right"
    ua, fa = a.upper_arm, a.forearm
    # the default table: de Leva 1996, sex unspecified (the mean of its male and female rows)
    t = DE_LEVA_1996["unspecified"].upper_arm
    assert ua.length_m == 0.32
    assert ua.mass_kg == pytest.approx(t.mass_fraction * 90, rel=1e-12)
    assert ua.com_from_proximal_m == pytest.approx(t.com_fraction * 0.32, rel=1e-12)
    np.testing.assert_allclose(ua.inertia_com_kgm2,
                               t.mass_fraction * 90 * (0.32 * np.array([t.r_transverse, t.r_sagittal, t.r_longitudinal])) ** 2)
    np.testing.assert_allclose(ua.sensor_position_m, [0, 0, -0.55 * 0.32])
    assert fa.mass_kg == 2.0 and fa.length_m == pytest.approx(length_from_height("forearm", 1.738))
    table_fa = build_athlete(90.0).forearm  # a measured mass scales the table's inertia
    np.testing.assert_allclose(fa.inertia_com_kgm2, table_fa.inertia_com_kgm2 * 2.0 / table_fa.mass_kg)
    assert_same_segment(ua, build_athlete(90.0, upper_arm=SegmentGiven(length_m=0.32)).upper_arm)
    m = a.body_model
    assert (m.table, m.sex, m.height_source) == ("de_leva_1996", "unspecified", "estimated")
    assert [m.source(p) for p in ("upper_arm.length_m", "upper_arm.mass_kg", "forearm.mass_kg",
                                  "forearm.length_m")] == ["measured", "estimated", "measured", "estimated"]


def test_full_session_json(tmp_path, h):
    a = load_with_session(tmp_path, h, json.dumps({"athlete": SPEC_ATHLETE})).athlete
    assert a.body_mass_kg == 80.0
    assert a.upper_arm.mass_kg == 2.2 and a.upper_arm.com_from_proximal_m == 0.13
    np.testing.assert_array_equal(a.upper_arm.inertia_com_kgm2, [0.0132, 0.0132, 0.0019])
    np.testing.assert_array_equal(a.forearm.sensor_position_m, [0.01, 0.02, -0.2])
    assert a.upper_arm.sensor_position_m.dtype == np.float64


def with_value(path: str, value) -> dict:
    doc = json.loads(json.dumps({"athlete": SPEC_ATHLETE}))
    keys = path.split(".")
    obj = doc
    for k in keys[:-1]:
        obj = obj[k]
    obj[keys[-1]] = value
    return doc


@pytest.mark.parametrize("path, value, words", [
    ("athlete.body_mass_kg", 10, "outside the plausible range 20–250 kg"),
    ("athlete.body_mass_kg", 300, "outside the plausible range"),
    ("athlete.body_mass_kg", "80", 'must be a number (kg), not "80"'),
    ("athlete.body_mass_kg", True, "must be a number"),
    ("athlete.handedness", "both", 'must be "right" or "left", not "both"'),
    ("athlete.handedness", 1, 'must be "right" or "left"'),
    ("athlete.upper_arm", [1, 2], "must be an object"),
    ("athlete.upper_arm.length_m", 0.05, "outside the plausible range 0.1–0.6 m"),
    ("athlete.forearm.length_m", 1.2, "outside the plausible range"),
    ("athlete.upper_arm.mass_kg", -2.2, "must be greater than 0 kg"),
    ("athlete.upper_arm.mass_kg", 0, "must be greater than 0 kg"),
    ("athlete.forearm.com_from_proximal_m", 0.3, "centre of mass must lie between the joints"),
    ("athlete.upper_arm.com_from_proximal_m", -0.1, "greater than 0"),
    ("athlete.upper_arm.inertia_com_kgm2", [0.0132, 0.0132], "must be a list of 3 positive numbers"),
    ("athlete.upper_arm.inertia_com_kgm2", [0.0132, -0.0132, 0.0019], "3 positive numbers"),
    ("athlete.upper_arm.inertia_com_kgm2", 0.0132, "must be a list"),
    ("athlete.upper_arm.inertia_com_kgm2", [0.0019, 0.0019, 0.0132], "not physically possible"),
    ("athlete.forearm.sensor_position_m", [0, "0", -0.2], "must be a list of 3 numbers"),
    ("athlete.forearm.sensor_position_m", [0, 0, -16], "within 1 m of the joint"),
])
def test_session_json_validation(tmp_path, h, path, value, words):
    e = session_err(tmp_path, h, with_value(path, value))
    assert e.field == path
    assert words in e.reason, e.reason


def test_non_finite_numbers_in_json(tmp_path, h):
    e = session_err(tmp_path, h, '{"athlete": {"body_mass_kg": NaN}}')
    assert e.field == "athlete.body_mass_kg" and "finite" in e.reason
    e = session_err(tmp_path, h, '{"athlete": {"upper_arm": {"sensor_position_m": [0, Infinity, 0]}}}')
    assert e.field == "athlete.upper_arm.sensor_position_m" and "finite" in e.reason


def test_invalid_json_names_the_line(tmp_path, h):
    e = session_err(tmp_path, h, '{\n  "athlete": {\n    "body_mass_kg": 80,\n  }\n}\n')
    assert e.line == 4 and "not valid JSON" in e.reason
    e = session_err(tmp_path, h, "[1, 2]")
    assert "must be a JSON object" in e.reason and "a list" in e.reason
    e = session_err(tmp_path, h, b"\xff\xfe{")
    assert "UTF-8" in e.reason
    e = session_err(tmp_path, h, "  ")
    assert "empty" in e.reason


def test_parse_session_json_directly():
    athlete, warnings = parse_session_json(b'{"athlete": {"handedness": "left"}, "date": "2026-05-01"}')
    assert athlete.handedness == "left" and athlete.body_mass_kg == 75.0
    assert warnings == ['session.json: unknown key "date" ignored']


def test_unknown_keys_are_warnings(tmp_path, h):
    doc = {"athelete": {"body_mass_kg": 95}, "notes": "x",
           "athlete": {"body_mass_kg": 70, "hand": "left", "forearm": {"lenght_m": 0.3}}}
    b = load_with_session(tmp_path, h, json.dumps(doc))
    assert b.warnings == (
        'session.json: unknown key "athelete" ignored (did you mean "athlete"?)',
        'session.json: unknown key "notes" ignored',
        'session.json: unknown key "athlete.hand" ignored',
        'session.json: unknown key "athlete.forearm.lenght_m" ignored (did you mean "length_m"?)',
    )
    assert b.athlete.body_mass_kg == 70.0 and b.athlete.handedness == "right"
    assert b.athlete.forearm.length_m == Athlete().forearm.length_m


# ------------------------------------------------------------------------------------- athlete JSON

positive = st.floats(min_value=1e-4, max_value=10.0)


@settings(max_examples=50, deadline=None)
@given(body=st.floats(20, 250), hand=st.sampled_from(["right", "left"]), lengths=st.tuples(
    st.floats(0.1, 0.6), st.floats(0.1, 0.6)), masses=st.tuples(positive, positive),
    fracs=st.tuples(st.floats(0.01, 0.99), st.floats(0.01, 0.99)),
    sensor=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3))
def test_athlete_json_round_trip(body, hand, lengths, masses, fracs, sensor):
    segs = [segment_params(body, d, length_m=L, mass_kg=m, com_from_proximal_m=f * L,
                           sensor_position_m=np.array(sensor))
            for d, L, m, f in zip((UPPER_ARM_DEFAULTS, FOREARM_DEFAULTS), lengths, masses, fracs)]
    athlete = Athlete(body_mass_kg=body, handedness=hand, upper_arm=segs[0], forearm=segs[1])
    obj = athlete_to_json(athlete)
    back, warnings = athlete_from_json(json.loads(json.dumps(obj)))
    assert warnings == []
    assert_same_athlete(back, athlete)
    assert sorted(obj) == ["body_mass_kg", "forearm", "handedness", "upper_arm"]
    assert isinstance(obj["upper_arm"]["inertia_com_kgm2"], list)


def test_athlete_to_json_of_defaults_is_the_spec_shape():
    obj = athlete_to_json(build_athlete())
    assert obj["body_mass_kg"] == 75.0 and obj["handedness"] == "right"
    assert (obj["height_m"], obj["sex"], obj["body_table"]) == (1.738, "unspecified", "de_leva_1996")
    assert obj["upper_arm"]["length_m"] == pytest.approx(1.738 * (0.2817 + 0.2751) / (1.741 + 1.735))
    assert obj["upper_arm"]["mass_kg"] == pytest.approx((0.0271 + 0.0255) / 2 * 75)
    lf = 1.738 * (0.2689 + 0.2643) / (1.741 + 1.735)
    assert obj["forearm"]["sensor_position_m"] == pytest.approx([0.0, 0.0, -0.7 * lf])
    assert len(obj["estimated"]) == 11  # nothing was given: the height and every segment value
    json.dumps(obj)  # plain JSON types only
    obj = athlete_to_json(Athlete())  # segments set directly: no body model, nothing marked estimated
    assert sorted(obj) == ["body_mass_kg", "forearm", "handedness", "upper_arm"]


# ------------------------------------------------------------------------------------- write_bundle


def test_write_bundle_files_and_refusals(tmp_path, h):
    arm = h.make_arm(10, mag=False)
    write_bundle(tmp_path / "w", arm, extra_files={"notes.json": b'{"a": 1}',
                                                   "sub/readme.txt": "héllo"})
    assert sorted(p.relative_to(tmp_path / "w").as_posix() for p in (tmp_path / "w").rglob("*") if p.is_file()) \
        == ["forearm.csv", "notes.json", "sub/readme.txt", "upper_arm.csv"]
    assert (tmp_path / "w" / "sub" / "readme.txt").read_bytes() == "héllo".encode()
    b = load_bundle(tmp_path / "w")
    assert_same_athlete(b.athlete, Athlete())

    write_bundle(tmp_path / "w2.zip", arm, extra_files={"session.json": '{"athlete": {"body_mass_kg": 99}}'})
    assert load_bundle(tmp_path / "w2.zip").athlete.body_mass_kg == 99.0
    assert not (tmp_path / "w2.zip.partial").exists()

    for bad in ("/abs.txt", "../up.txt", "a\\b.txt", "forearm.csv", ""):
        with pytest.raises(ValueError):
            write_bundle(tmp_path / "w3", arm, extra_files={bad: "x"})
    with pytest.raises(ValueError, match="session.json"):
        write_bundle(tmp_path / "w3", arm, Athlete(), extra_files={"session.json": "{}"})
    with pytest.raises(ValueError, match="could not be loaded back"):
        write_bundle(tmp_path / "w4", arm, Athlete(body_mass_kg=400.0))
    write_bundle(tmp_path / "w5", arm, ball_mass_kg=0.145)  # a ball without an athlete is not dropped
    b = load_bundle(tmp_path / "w5")
    assert b.ball_mass_kg == 0.145
    assert_same_athlete(b.athlete, Athlete())


def test_write_bundle_session_json_content(tmp_path, h):
    athlete = athlete_from_json({"body_mass_kg": 82, "handedness": "left"})[0]
    write_bundle(tmp_path / "w", h.make_arm(5), athlete)
    doc = json.loads((tmp_path / "w" / "session.json").read_text())
    assert doc == {"athlete": athlete_to_json(athlete)}
    assert doc["athlete"]["handedness"] == "left"


def test_arm_recording_types(tmp_path, h):
    write_bundle(tmp_path / "t", h.make_arm(8))
    rec = load_bundle(tmp_path / "t").recording
    assert isinstance(rec, ArmRecording) and rec.has_mag
    assert rec.upper_arm.gyr_rps.shape == (8, 3) and rec.t_s.shape == (8,)


def test_a_bad_calibration_json_is_refused_naming_the_field(tmp_path, h):
    arm = h.make_arm(20)
    write_bundle(tmp_path / "b", arm, extra_files={
        "calibration.json": '{"forearm": {"gyroscope": {"offset_dps": [0, 0, 0], "matrix": [[1, 0], [0, 1]]}}}'})
    with pytest.raises(InputError) as e:
        load_bundle(tmp_path / "b")
    assert e.value.file == "calibration.json" and "forearm.gyroscope.matrix" in str(e.value)
