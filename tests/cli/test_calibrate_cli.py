"""``throwlab calibrate``: real processes on simulated raw x-io recordings with a known truth.

The command runs as ``python -m throwlab calibrate`` once the main parser registers it
(``add_calibrate_parser``), and as ``python -m throwlab.cli_calibrate calibrate`` (the same parser on its own)
until then; the parser itself is also checked in-process.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.linalg import sqrtm

from throwlab.cli_calibrate import add_calibrate_parser, cmd_calibrate
from throwlab.formats.calibration_json import read_imu_calibration_file
from throwlab.formats.xio_csv import write_xio_csv
from throwlab.motion.recording import STANDARD_GRAVITY_MPS2
from throwlab.motion.simulate_calibration import (
    CalibrationSimSettings,
    random_calibration_truth,
    simulate_accel_calibration,
    simulate_gyro_calibration,
    simulate_mag_calibration,
)


def _wired() -> bool:
    from throwlab.cli import build_parser
    try:
        build_parser().parse_args(["calibrate", "accel", "x.csv", "--out", "y.json"])
    except SystemExit:
        return False
    return True


CMD = [sys.executable, "-m", "throwlab"] if _wired() else [sys.executable, "-m", "throwlab.cli_calibrate"]
DEG = np.pi / 180.0
MG = STANDARD_GRAVITY_MPS2 / 1000.0
SIM = CalibrationSimSettings(fs_hz=100.0, still_s=3.0)


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CMD, "calibrate", *args], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """Raw recordings of one simulated IMU (files in a folder) and its true calibration."""
    d = tmp_path_factory.mktemp("bench")
    truth = random_calibration_truth(21)
    for axis, rec in zip("xyz", simulate_gyro_calibration(truth, rotation_s=12.0, settings=SIM, seed=21)):
        write_xio_csv(rec, d / f"gyro_{axis}.csv")
    write_xio_csv(simulate_accel_calibration(truth, settings=SIM, seed=22), d / "six.csv")
    write_xio_csv(simulate_accel_calibration(truth, ("+Z", "-Z", "+X", "-X", "+Y"), SIM, seed=22), d / "five.csv")
    write_xio_csv(simulate_mag_calibration(truth, duration_s=40.0, settings=SIM, seed=23), d / "tumble.csv")
    write_xio_csv(simulate_mag_calibration(truth, duration_s=40.0, flat=True, settings=SIM, seed=23),
                  d / "flat.csv")
    return d, truth


def test_three_sensors_merge_into_one_file(bench, tmp_path):
    d, truth = bench
    out = tmp_path / "imu1.json"
    r = run("gyro", *(str(d / f"gyro_{a}.csv") for a in "xyz"), "--angle-deg", "7200", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "gyroscope: 3 rotation(s) from 3 recording(s)" in r.stdout and "off-axis" in r.stdout
    assert f"gyroscope written to {out}" in r.stdout
    cal, obj = read_imu_calibration_file(out)
    assert set(obj) == {"gyroscope", "fit"}
    assert np.abs(np.diag(cal.gyroscope.matrix) / np.diag(truth.gyroscope.matrix) - 1).max() < 2e-3
    gyro_section = obj["gyroscope"]

    r = run("accel", str(d / "six.csv"), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "(kept gyroscope)" in r.stdout and "tilt" in r.stdout
    r = run("mag", str(d / "tumble.csv"), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "(kept gyroscope, accelerometer)" in r.stdout and "field-norm residual" in r.stdout

    cal, obj = read_imu_calibration_file(out)
    assert list(obj) == ["gyroscope", "accelerometer", "magnetometer", "fit"]
    assert obj["gyroscope"] == gyro_section                       # kept verbatim
    assert set(obj["fit"]) == {"gyroscope", "accelerometer", "magnetometer"}
    assert obj["fit"]["gyroscope"]["source_files"] == ["gyro_x.csv", "gyro_y.csv", "gyro_z.csv"]
    assert obj["fit"]["gyroscope"]["angle_deg"] == 7200.0
    assert np.abs(cal.accelerometer.offset - truth.accelerometer.offset).max() < 1.0 * MG
    mag_fit = obj["fit"]["magnetometer"]
    assert mag_fit["residual_pct"] < 1.0 and mag_fit["coverage"] >= 0.1
    assert np.abs(cal.magnetometer.offset - truth.magnetometer.offset).max() < 0.1
    # File units: the gyro offset in °/s, the accelerometer's in g.
    np.testing.assert_allclose(obj["gyroscope"]["offset_dps"], cal.gyroscope.offset / DEG, rtol=1e-9)
    np.testing.assert_allclose(obj["accelerometer"]["offset_g"], cal.accelerometer.offset / STANDARD_GRAVITY_MPS2,
                               rtol=1e-9)


def test_a_section_is_replaced_and_foreign_sections_kept_verbatim(bench, tmp_path):
    d, truth = bench
    out = tmp_path / "cal.json"
    mine = {"magnetometer": {"offset_ut": [1.5, 2.5, 3.5], "matrix": [[1.25, 0, 0], [0, 1, 0], [0, 0, 1]]},
            "accelerometer": {"offset_g": [9, 9, 9]}, "fit": {"magnetometer": {"note": "by hand"}}}
    out.write_text(json.dumps(mine))
    r = run("accel", str(d / "six.csv"), "--out", str(out))
    assert r.returncode == 0, r.stderr
    obj = json.loads(out.read_text())
    assert obj["magnetometer"] == mine["magnetometer"]
    assert obj["fit"]["magnetometer"] == {"note": "by hand"}
    assert obj["accelerometer"]["offset_g"] != [9, 9, 9]
    assert "accelerometer" in obj["fit"]


@pytest.mark.parametrize("args, message", [
    (["mag", "{d}/flat.csv"], "throwlab: error: flat.csv: magnetometer: the IMU was not turned through enough "
                              "orientations"),
    (["accel", "{d}/five.csv"], "throwlab: error: five.csv: accelerometer: no still window with the sensor's -Y "
                                "axis pointing up"),
    (["gyro", "{d}/gyro_x.csv", "{d}/gyro_z.csv", "--angle-deg", "7200"],
     "throwlab: error: gyro_x.csv, gyro_z.csv: gyroscope: no rotation about the sensor's Y axis"),
    (["gyro", "{d}/gyro_x.csv", "--angle-deg", "10"], "throwlab: error: --angle-deg 10: give the total angle"),
    (["gyro", "{d}/gyro_x.csv"], "the following arguments are required: --angle-deg"),
    (["mag", "{d}/missing.csv"], "throwlab: error: missing.csv: file not found"),
    (["mag", "{d}/six.csv", "{d}/bad.csv"], 'throwlab: error: bad.csv, line 2, column "Gyroscope X (deg/s)": not a '
                                            "number: 'abc'"),
])
def test_refusals_exit_2_naming_the_file_and_write_nothing(bench, tmp_path, args, message):
    d, _ = bench
    (d / "bad.csv").write_text("Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),"
                               "Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)\n0,abc,0,0,0,0,1\n")
    out = tmp_path / "cal.json"
    before = '{"gyroscope": {"offset_dps": [1, 2, 3]}}\n'
    out.write_text(before)
    r = run(*(a.format(d=d) for a in args), "--out", str(out))
    assert r.returncode == 2
    assert message in r.stderr
    assert out.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cal.json"]  # no temporary file left behind


def test_a_broken_calibration_file_is_not_overwritten(bench, tmp_path):
    d, _ = bench
    out = tmp_path / "cal.json"
    out.write_text('{"gyroscope": {"matrix": [[1, 0], [0, 1]]}}')
    r = run("accel", str(d / "six.csv"), "--out", str(out))
    assert r.returncode == 2
    assert 'throwlab: error: cal.json, field "gyroscope.matrix": must be 3 lists of 3 numbers' in r.stderr
    assert out.read_text() == '{"gyroscope": {"matrix": [[1, 0], [0, 1]]}}'


def test_help_explains_each_protocol():
    r = run("--help")
    assert r.returncode == 0
    text = " ".join(r.stdout.split())
    for words in ("rotate it about one sensor axis through a known angle", "six orientations",
                  "rotate the IMU slowly through as many orientations as possible"):
        assert words in text
    r = run("gyro", "--help")
    assert r.returncode == 0 and "--angle-deg" in r.stdout and "accelerometer" not in r.stdout


def test_parser_in_process(bench, tmp_path, capsys):
    d, truth = bench
    p = argparse.ArgumentParser(prog="throwlab")
    add_calibrate_parser(p.add_subparsers(dest="command", required=True))
    out = tmp_path / "cal.json"
    args = p.parse_args(["calibrate", "mag", str(d / "tumble.csv"), "--out", str(out), "--field-ut", "48"])
    assert args.func is cmd_calibrate and args.sensor == "mag" and args.field_ut == 48.0
    assert args.func(args) == 0
    assert "field strength 48.00 µT" in capsys.readouterr().out
    cal, _ = read_imu_calibration_file(out)
    M = truth.magnetometer.matrix
    P = np.real(sqrtm(M.T @ M))  # the soft iron that field norms reveal (the misalignment R of M = R·P is not)
    assert np.abs(cal.magnetometer.matrix - P).max() < 2e-3
    with pytest.raises(SystemExit):
        p.parse_args(["calibrate", "compass", "x.csv", "--out", "y.json"])
