"""Security audit (issue 12, item 2): no input makes a result non-finite, and no output is anything but strict JSON.

The audit: a session.json segment mass or inertia of 1e308 passed validation; the results then held Infinity
and NaN — invalid JSON from the API and from ``--json`` — and the CLI's table printed ``nan`` with the verdict
"ok". Now every body and sensor number in session.json and calibration.json is checked against a plausible
physical range (the error names the field), every CSV cell against its sensor's range (file, line, column),
and the writers refuse NaN / infinity (naming where it is) instead of writing ``NaN`` tokens.
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from throwlab.formats import InputError, athlete_from_json, format_xio_csv, load_bundle, read_xio_csv
from throwlab.formats.bundle import load_bundle_files, parse_session_json
from throwlab.formats.calibration_json import parse_bundle_calibration
from throwlab.formats.results_json import NonFiniteResult, dumps_strict, find_non_finite, write_json_atomic
from throwlab.formats.xio_csv import XIO_COLUMNS

SPEC_ATHLETE = {
    "body_mass_kg": 80, "handedness": "right",
    "upper_arm": {"length_m": 0.30, "mass_kg": 2.2, "com_from_proximal_m": 0.13,
                  "inertia_com_kgm2": [0.0132, 0.0132, 0.0019], "sensor_position_m": [0, 0, -0.16]},
    "forearm": {"length_m": 0.27, "mass_kg": 1.7, "com_from_proximal_m": 0.15,
                "inertia_com_kgm2": [0.011, 0.011, 0.0012], "sensor_position_m": [0.01, 0.02, -0.2]},
}


def _number_paths(obj, path=""):
    """(JSON path, path to the number, index or None) of every number in ``obj``."""
    for k, v in obj.items():
        p = f"{path}.{k}" if path else k
        if isinstance(v, dict):
            yield from _number_paths(v, p)
        elif isinstance(v, list):
            for i in range(len(v)):
                yield p, i
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            yield p, None


NUMBERS = list(_number_paths(SPEC_ATHLETE))


def _with(obj: dict, path: str, index, value) -> dict:
    out = copy.deepcopy(obj)
    *parents, key = path.split(".")
    target = out
    for p in parents:
        target = target[p]
    if index is None:
        target[key] = value
    else:
        target[key][index] = value
    return out


def test_every_number_of_the_athlete_is_checked():
    assert len(NUMBERS) == 19  # body mass; per segment length, mass, COM, 3 inertias, 3 sensor coordinates
    athlete, warnings = athlete_from_json(SPEC_ATHLETE)
    assert warnings == [] and athlete.upper_arm.mass_kg == 2.2


@pytest.mark.parametrize("value", [1e308, -1e308, 1e30])
@pytest.mark.parametrize("path, index", NUMBERS, ids=[f"{p}[{i}]" if i is not None else p for p, i in NUMBERS])
def test_an_implausible_body_or_sensor_number_is_refused_naming_its_field(path, index, value):
    doc = {"athlete": _with(SPEC_ATHLETE, path, index, value)}
    with pytest.raises(InputError) as ei:
        parse_session_json(json.dumps(doc).encode())
    assert ei.value.file == "session.json"
    assert ei.value.field == f"athlete.{path}", ei.value


@pytest.mark.parametrize("path, value, words", [
    ("upper_arm.mass_kg", 1e308, "more than a segment of the arm weighs (at most 25 kg"),
    ("forearm.mass_kg", 30, "at most 25 kg"),
    ("upper_arm.inertia_com_kgm2", [1e308, 1e308, 1e308], "at most 2.5 kg·m²"),
    ("forearm.inertia_com_kgm2", [3, 3, 3], "at most 2.5 kg·m²"),
    ("forearm.sensor_position_m", [1e308, 0, 0], "within 1 m of the joint"),
])
def test_the_audits_values_get_a_message_with_the_range(path, value, words):
    doc = {"athlete": _with(SPEC_ATHLETE, path, None, value)}
    with pytest.raises(InputError) as ei:
        parse_session_json(json.dumps(doc).encode())
    assert ei.value.field == f"athlete.{path}" and words in ei.value.reason, ei.value


def test_the_ball_mass_and_non_finite_tokens_are_refused():
    for text in ('{"ball_mass_kg": 1e308}', '{"athlete": {"upper_arm": {"mass_kg": Infinity}}}',
                 '{"athlete": {"forearm": {"inertia_com_kgm2": [NaN, 1, 1]}}}'):
        files = {"upper_arm.csv": CSV, "forearm.csv": CSV, "session.json": text.encode()}
        with pytest.raises(InputError) as ei:
            load_bundle_files(files, "b")
        assert ei.value.file == "session.json" and ei.value.field is not None, ei.value


# ------------------------------------------------------------------------------------ calibration.json

GOOD = {"gyroscope": {"offset_dps": [0.5, -0.2, 0.1], "matrix": [[1.01, 0, 0], [0, 0.99, 0], [0, 0, 1]]},
        "accelerometer": {"offset_g": [0.01, 0, -0.02], "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]},
        "magnetometer": {"offset_ut": [12, -30, 4], "matrix": [[1.1, 0.02, 0], [0.02, 0.95, 0], [0, 0, 1]]}}


@pytest.mark.parametrize("section, key, value, words", [
    ("gyroscope", "offset_dps", [1e300, 0, 0], "not a calibration (at most ±2000 °/s"),
    ("accelerometer", "offset_g", [0, -1e300, 0], "at most ±16 g"),
    ("magnetometer", "offset_ut", [0, 0, 6000], "at most ±5000 µT"),
    ("gyroscope", "matrix", [[1e300, 0, 0], [0, 1e300, 0], [0, 0, 1e300]], "an entry of 1e+300"),
    ("accelerometer", "matrix", [[1e-300, 0, 0], [0, 1e-300, 0], [0, 0, 1e-300]], "scales by 1e-300"),
    ("magnetometer", "matrix", [[20, 0, 0], [0, 20, 0], [0, 0, 20]], "an entry of 20"),
])
def test_an_implausible_calibration_is_refused_naming_its_field(section, key, value, words):
    doc = {"forearm": copy.deepcopy(GOOD)}
    doc["forearm"][section][key] = value
    with pytest.raises(InputError) as ei:
        parse_bundle_calibration(json.dumps(doc).encode())
    assert ei.value.field == f"forearm.{section}.{key}" and words in ei.value.reason, ei.value
    assert set(parse_bundle_calibration(json.dumps({"forearm": GOOD}).encode())) == {"forearm"}


def test_a_non_finite_number_in_a_calibrations_fit_is_refused():
    doc = {"upper_arm": dict(GOOD, fit={"gyroscope": {"residuals": [0.1, float("nan")]}})}
    with pytest.raises(InputError) as ei:
        parse_bundle_calibration(json.dumps(doc).encode())
    assert ei.value.field == "upper_arm.fit.gyroscope.residuals[1]"


# ---------------------------------------------------------------------------------------------- CSV cells

HEADER = ",".join(XIO_COLUMNS)
CSV = f"{HEADER}\n0,0,0,0,0,0,1,20,0,40\n0.001,0,0,0,0,0,1,20,0,40\n".encode()


@pytest.mark.parametrize("column, value, words", [
    (1, "1e300", "1e300 deg/s is outside the plausible range (at most ±100000 deg/s"),
    (2, "-2e5", "at most ±100000 deg/s"),
    (5, "1e300", "1e300 g is outside the plausible range (at most ±10000 g"),
    (8, "1e6", "at most ±100000 uT"),
    (0, "1e300", "at most ±1e+10 s"),
    (3, "NaN", "not a finite number: 'NaN'"),
    (4, "inf", "not a finite number: 'inf'"),
    (6, "1e400", "not a finite number: '1e400' (too large)"),
])
def test_an_implausible_csv_cell_is_refused_with_file_line_and_column(column, value, words):
    rows = [f"{i * 0.001:.7f},0.5,-0.5,1,0.01,0.02,0.98,20,1,40" for i in range(50)]
    cells = rows[20].split(",")
    cells[column] = value
    rows[20] = ",".join(cells)
    with pytest.raises(InputError) as ei:
        read_xio_csv(("\n".join([HEADER, *rows]) + "\n").encode(), name="forearm.csv")
    assert (ei.value.file, ei.value.line, ei.value.field) == ("forearm.csv", 22, XIO_COLUMNS[column]), ei.value
    assert words in ei.value.reason, ei.value.reason


def test_the_writer_refuses_what_the_reader_refuses():
    from throwlab.motion.recording import ImuRecording

    t = np.arange(3) * 0.01
    with pytest.raises(ValueError, match="Gyroscope X"):
        format_xio_csv(ImuRecording(t, np.array([[1e300, 0, 0]] * 3), np.zeros((3, 3))))


# ----------------------------------------------------------------------------------- strict JSON writing


def test_dumps_strict_names_the_first_non_finite_value():
    doc = {"throws": [{"kinetics": {"peaks": {"elbow_varus_torque_nm": {"value": 1.0}}}},
                      {"kinetics": {"peaks": {"elbow_varus_torque_nm": {"value": math.inf}}}}],
           "series": np.array([1.0, np.nan])}
    assert find_non_finite(doc) == "throws[1].kinetics.peaks.elbow_varus_torque_nm.value"
    with pytest.raises(NonFiniteResult) as ei:
        dumps_strict(doc)
    assert ei.value.path == "throws[1].kinetics.peaks.elbow_varus_torque_nm.value"
    assert find_non_finite({"a": [np.array([0.0, 1.0, np.nan])]}) == "a[0][2]"
    assert dumps_strict({"a": [1.5, None]}) == '{"a": [1.5, null]}'


def test_write_json_atomic_writes_strict_json_or_nothing(tmp_path):
    out = tmp_path / "r.json"
    with pytest.raises(NonFiniteResult, match=r"at x\[1\]"):
        write_json_atomic(out, {"x": [0.0, float("nan")]})
    assert not out.exists() and list(tmp_path.iterdir()) == []
    write_json_atomic(out, {"x": [0.0, 1.0]})
    assert json.loads(out.read_text(), parse_constant=_refuse) == {"x": [0.0, 1.0]}


def _refuse(token):
    raise AssertionError(f"{token} in the output")


def test_a_real_bundle_loads_and_its_results_are_strict_json(tmp_path):
    """The same file with a plausible athlete: accepted, and its results serialise strictly."""
    from throwlab.formats.bundle import write_bundle
    from throwlab.formats.results_json import session_to_dict
    from throwlab.motion.pipeline import analyze_session
    from throwlab.motion.simulate import SimulationSettings, simulate_session

    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=1, seed=5))
    write_bundle(tmp_path / "b.zip", sim.recording, sim.athlete)
    b = load_bundle(tmp_path / "b.zip")
    text = dumps_strict(session_to_dict(analyze_session(b.recording, b.athlete)))
    assert json.loads(text, parse_constant=_refuse)["throws"]
