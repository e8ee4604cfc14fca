"""Calibration (seed appendix A.2): the measurement model, the three fits, the calibration file.

Layers: analytic motion (a steady turntable spin is not still), the calibration simulator's exact truth (every
fit recovers the simulated parameters within stated bounds; refusals of recordings that cannot determine
them), round trips (apply ∘ corrupt = identity, JSON write → read), and the vendor's real recording (not a
calibration: the magnetometer fit must refuse it).

Run as a script for the recovery errors over many random sensors: ``python tests/motion/test_calibration.py``.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.linalg import sqrtm

from throwlab.formats.calibration_json import (
    format_calibration_json,
    imu_calibration_to_json,
    parse_bundle_calibration,
    parse_imu_calibration,
)
from throwlab.formats.errors import InputError
from throwlab.motion.calibration import (
    AccelFitSettings,
    CalibrationError,
    ImuCalibration,
    MagFitSettings,
    SensorCalibration,
    apply_calibration,
    direction_coverage,
    find_still_windows,
    fit_accelerometer,
    fit_gyroscope,
    fit_magnetometer,
)
from throwlab.motion.recording import STANDARD_GRAVITY_MPS2, ImuRecording
from throwlab.motion.simulate_calibration import (
    CalibrationSimSettings,
    corrupt,
    random_calibration_truth,
    simulate_accel_calibration,
    simulate_gyro_calibration,
    simulate_mag_calibration,
)

DEG = np.pi / 180.0
MG = STANDARD_GRAVITY_MPS2 / 1000.0
ANGLE = 7200.0 * DEG
SHARED_DIR = Path(os.environ.get("THROWLAB_SHARED", Path(__file__).resolve().parents[3] / "shared"))
XIO_SAMPLE = SHARED_DIR / "data" / "formats" / "xio_fusion" / "sensor_data.csv"

#: Stated bounds (the issue's): gyro scale 0.2 %, accelerometer bias 1 mg, magnetometer field-norm residual 1 %.
GYRO_SCALE_TOL = 2e-3
ACC_BIAS_TOL_MPS2 = 1.0 * MG
MAG_RESIDUAL_PCT = 1.0


def polar_factor(M: np.ndarray) -> np.ndarray:
    """The symmetric positive-definite factor P of M = R·P: what field norms can reveal of a soft-iron M."""
    return np.real(sqrtm(M.T @ M))


# ------------------------------------------------------------------------------------------ the model
well_conditioned = st.tuples(
    st.lists(st.floats(-0.2, 0.2), min_size=9, max_size=9),
    st.lists(st.floats(-50, 50), min_size=3, max_size=3),
).map(lambda t: SensorCalibration(np.array(t[1]), np.eye(3) + np.array(t[0]).reshape(3, 3)))


@settings(max_examples=50, deadline=None)
@given(gyr=well_conditioned, acc=well_conditioned, mag=well_conditioned, seed=st.integers(0, 2**16),
       which=st.sets(st.sampled_from(["gyroscope", "accelerometer", "magnetometer"])))
def test_apply_undoes_corrupt_exactly(gyr, acc, mag, seed, which):
    rng = np.random.default_rng(seed)
    n = 40
    rec = ImuRecording(np.arange(n) / 100.0, rng.normal(0, 5, (n, 3)), rng.normal(0, 20, (n, 3)),
                       rng.normal(0, 50, (n, 3)))
    before = [a.copy() for a in (rec.t_s, rec.gyr_rps, rec.acc_mps2, rec.mag_ut)]
    parts = dict(gyroscope=gyr, accelerometer=acc, magnetometer=mag)
    truth = ImuCalibration(**{k: v for k, v in parts.items() if k in which})
    raw = corrupt(rec, truth)
    back = apply_calibration(raw, truth)
    for a, b in zip((rec.gyr_rps, rec.acc_mps2, rec.mag_ut), (back.gyr_rps, back.acc_mps2, back.mag_ut)):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-10 * (1 + np.abs(a).max()))
    for name, c in parts.items():  # a corrected sensor really changed; a missing section left it alone
        x = getattr(rec, {"gyroscope": "gyr_rps", "accelerometer": "acc_mps2", "magnetometer": "mag_ut"}[name])
        y = getattr(raw, {"gyroscope": "gyr_rps", "accelerometer": "acc_mps2", "magnetometer": "mag_ut"}[name])
        assert (name in which) != np.array_equal(x, y)
    for a, b in zip(before, (rec.t_s, rec.gyr_rps, rec.acc_mps2, rec.mag_ut)):
        assert np.array_equal(a, b)  # the caller's arrays are never modified
    assert back.gyr_rps is not rec.gyr_rps and back.t_s is not rec.t_s


def test_model_is_eq_73_and_checks_shapes():
    c = SensorCalibration(np.array([1.0, 2.0, 3.0]), np.diag([2.0, 3.0, 4.0]))
    np.testing.assert_allclose(c.apply(np.array([2.0, 2.0, 2.0])), [2.0, 0.0, -4.0])
    np.testing.assert_allclose(c.apply(np.ones((5, 3))), np.tile([0.0, -3.0, -8.0], (5, 1)))
    with pytest.raises(ValueError):
        SensorCalibration(np.zeros(2), np.eye(3))
    with pytest.raises(ValueError):
        SensorCalibration(np.zeros(3), np.full((3, 3), np.nan))
    rec = ImuRecording(np.arange(3.0), np.ones((3, 3)), np.ones((3, 3)), None)
    out = apply_calibration(rec, ImuCalibration(magnetometer=c))  # no magnetometer: its section is ignored
    assert out.mag_ut is None and np.array_equal(out.gyr_rps, rec.gyr_rps)


def test_a_steady_turntable_spin_is_quiet_but_not_still():
    fs = 200.0
    t = np.arange(int(16 * fs)) / fs
    rate = np.where((t >= 3) & (t < 13), 90.0 * DEG, 0.0)         # still 3 s, 90 °/s for 10 s, still 3 s
    gyr = np.column_stack([np.zeros_like(t), np.zeros_like(t), rate]) + 0.5 * DEG  # with a bias
    acc = np.tile([0.0, 0.0, STANDARD_GRAVITY_MPS2], (t.size, 1))  # axis vertical: the accelerometer is constant
    wins = find_still_windows(ImuRecording(t, gyr, acc))
    assert len(wins) == 2
    assert wins[0].t1_s < 3.0 and wins[1].t0_s > 13.0
    assert wins[0].t1_s > 2.5 and wins[1].t0_s < 13.5


# ------------------------------------------------------------------------------------------ gyroscope
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gyro_recovers_scale_and_bias(seed):
    truth = random_calibration_truth(seed)
    fit = fit_gyroscope(simulate_gyro_calibration(truth, seed=seed), ANGLE)
    s_true = np.diag(truth.gyroscope.matrix)
    assert np.abs(fit.scale / s_true - 1).max() < GYRO_SCALE_TOL
    np.testing.assert_allclose(fit.calibration.matrix, np.diag(fit.scale))
    # The bias drifts (0.002 °/s/s and a random walk): the offset is the still periods' mean.
    assert np.abs(fit.calibration.offset - truth.gyroscope.offset).max() < 0.01 * DEG
    assert [r.axis for r in fit.rotations] == [0, 1, 2]
    assert all(r.off_axis_deg < 1.5 for r in fit.rotations)
    np.testing.assert_allclose(fit.noise_dps, 0.07, rtol=0.05)


def test_gyro_one_recording_with_three_rotations_and_handling_moves():
    truth = random_calibration_truth(5)
    recs = simulate_gyro_calibration(truth, one_recording=True, seed=5)
    assert len(recs) == 1
    fit = fit_gyroscope(recs, ANGLE)
    assert fit.n_ignored_moves == 2 and len(fit.rotations) == 3
    assert np.abs(fit.scale / np.diag(truth.gyroscope.matrix) - 1).max() < GYRO_SCALE_TOL


def test_gyro_tilted_mount_biases_eq75_but_not_the_norm_fit():
    truth = random_calibration_truth(6)
    recs = simulate_gyro_calibration(truth, settings=CalibrationSimSettings(max_tilt_deg=8.0), seed=6)
    fit = fit_gyroscope(recs, ANGLE)
    s_true = np.diag(truth.gyroscope.matrix)
    assert np.abs(fit.scale / s_true - 1).max() < GYRO_SCALE_TOL
    # eq. 75 divides by one axis' share: cos(4…8°) − 1 = −0.24 … −0.97 %, beyond the bound.
    assert np.abs(fit.scale_eq75 / s_true - 1).max() > GYRO_SCALE_TOL


def test_gyro_repeated_rotations_have_consistent_angles():
    truth = random_calibration_truth(7)
    recs = simulate_gyro_calibration(truth, seed=7) + simulate_gyro_calibration(truth, axes="ZX", seed=8)
    fit = fit_gyroscope(recs, ANGLE)
    assert len(fit.rotations) == 5
    assert fit.angle_rms_error_deg < 0.02 * 7200 / 100  # over-determined: the rotations agree to 0.02 %
    assert np.abs(fit.scale / np.diag(truth.gyroscope.matrix) - 1).max() < GYRO_SCALE_TOL


@pytest.mark.parametrize("case, message, index", [
    ("off_axis", "is not about one sensor axis", 0),
    ("missing_axis", "no rotation about the sensor's Y axis", None),
    ("wrong_angle", "but the given angle is 3600°", 0),
    ("no_still", "still period", 0),
])
def test_gyro_refuses_recordings_that_cannot_determine_it(case, message, index):
    truth = random_calibration_truth(9)
    angle = ANGLE
    if case == "off_axis":
        recs = simulate_gyro_calibration(truth, settings=CalibrationSimSettings(max_tilt_deg=30.0), seed=9)
    elif case == "missing_axis":
        recs = simulate_gyro_calibration(truth, axes="XZ", seed=9)
    elif case == "wrong_angle":
        recs, angle = simulate_gyro_calibration(truth, seed=9), 3600.0 * DEG
    else:
        r = simulate_gyro_calibration(truth, seed=9)[0]
        i0, i1 = int(4.5 * 200), int(25.5 * 200)  # only the rotation, without its still periods
        recs = (r.slice(i0, i1),)
    with pytest.raises(CalibrationError, match=message) as e:
        fit_gyroscope(recs, angle)
    assert e.value.recording == index


# -------------------------------------------------------------------------------------- accelerometer
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_accel_recovers_bias_and_scale(seed):
    truth = random_calibration_truth(seed)
    rec = simulate_accel_calibration(truth, seed=seed)
    for refine in (True, False):  # the refined fit, and the seed's plain min–max (tilts ≤ 1°)
        fit = fit_accelerometer([rec], AccelFitSettings(refine=refine))
        assert np.abs(fit.calibration.offset - truth.accelerometer.offset).max() < ACC_BIAS_TOL_MPS2
        assert np.abs(np.diag(fit.calibration.matrix) / np.diag(truth.accelerometer.matrix) - 1).max() < 5e-4
    assert sorted(w.orientation for w in fit.windows) == sorted(["+X", "-X", "+Y", "-Y", "+Z", "-Z"])
    assert 2.5 < fit.residual_rms_mg < 3.5        # the simulated noise, 3 mg per axis
    assert all(0.4 < w.tilt_deg < 1.1 for w in fit.windows)


def test_accel_refinement_absorbs_larger_tilts_from_several_recordings():
    truth = random_calibration_truth(3)
    s = CalibrationSimSettings(max_tilt_deg=6.0)
    recs = [simulate_accel_calibration(truth, ("+Z", "-X", "+Y"), s, seed=3),
            simulate_accel_calibration(truth, ("-Z", "+X", "-Y"), s, seed=4)]
    fit = fit_accelerometer(recs)
    assert {w.recording for w in fit.windows} == {0, 1}
    assert np.abs(fit.calibration.offset - truth.accelerometer.offset).max() < 0.3 * MG
    assert fit.residual_minmax_mg > 0.5          # min–max reads the 3–6° tilts as a scale error


@pytest.mark.parametrize("orientations, tilt, message", [
    (("+Z", "-Z", "+X", "-X", "+Y"), 1.0, "no still window with the sensor's -Y axis pointing up"),
    (("+Z", "-Z", "+X", "-X", "+Y", "-Y"), 30.0, "away from axis-aligned"),
])
def test_accel_refuses_a_missing_or_tilted_orientation(orientations, tilt, message):
    truth = random_calibration_truth(4)
    rec = simulate_accel_calibration(truth, orientations, CalibrationSimSettings(max_tilt_deg=tilt), seed=4)
    with pytest.raises(CalibrationError, match=message) as e:
        fit_accelerometer([rec])
    assert e.value.recording == 0


# --------------------------------------------------------------------------------------- magnetometer
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mag_recovers_soft_and_hard_iron(seed):
    truth = random_calibration_truth(seed)
    fit = fit_magnetometer([simulate_mag_calibration(truth, seed=seed)])
    assert fit.residual_pct < MAG_RESIDUAL_PCT
    assert fit.residual_pct < 0.15 / 48 * 100 * 1.1          # at the noise level (0.15 µT of 48 µT)
    assert fit.residual_diagonal_pct > fit.residual_pct * 1.2  # the cross terms matter
    assert fit.residual_minmax_pct > fit.residual_diagonal_pct
    assert np.abs(fit.calibration.offset - truth.magnetometer.offset).max() < 0.05   # µT
    P = polar_factor(truth.magnetometer.matrix)
    k = 48.0 / fit.field_strength_ut       # the overall scale: det M = 1 (the sensor's own mean strength)
    assert abs(np.linalg.det(fit.calibration.matrix) - 1) < 1e-9
    assert np.abs(fit.calibration.matrix * k - P).max() < 1e-3
    assert fit.coverage > 0.15 and fit.coverage_calibrated > 0.15
    # Held out: a fresh noise-free recording of the same sensor, calibrated, has a constant field strength.
    clean = simulate_mag_calibration(ImuCalibration(), seed=seed + 100,
                                     settings=CalibrationSimSettings(mag_noise_ut=0.0))
    norm = np.linalg.norm(fit.calibration.apply(corrupt(clean, truth).mag_ut), axis=1)
    assert norm.std() / norm.mean() < 5e-4


def test_mag_normalises_to_a_given_field_strength():
    truth = random_calibration_truth(1)
    fit = fit_magnetometer([simulate_mag_calibration(truth, seed=1)], MagFitSettings(field_strength_ut=48.0))
    assert fit.field_strength_ut == 48.0
    assert np.abs(fit.calibration.matrix - polar_factor(truth.magnetometer.matrix)).max() < 1e-3


def test_mag_refuses_a_flat_rotation():
    truth = random_calibration_truth(2)
    rec = simulate_mag_calibration(truth, flat=True, seed=2)
    with pytest.raises(CalibrationError, match="not turned through enough orientations") as e:
        fit_magnetometer([rec])
    assert e.value.recording == 0
    # Without the coverage rule the fit itself gives up: a circle leaves a family of ellipsoids that fit.
    with pytest.raises(CalibrationError, match="does not converge"):
        fit_magnetometer([rec], MagFitSettings(min_coverage=0.0))


def test_the_vendor_sample_which_is_not_a_calibration_is_refused():
    # x-io's sample: 135 s handled at 100 Hz; magnetometer Z never turns positive (the sensor never points
    # its Z axis along the field's far side), so only part of the sphere is seen and a huge sphere fits.
    if not XIO_SAMPLE.exists():
        pytest.fail(f"vendor sample not found at {XIO_SAMPLE}: put the shared folder beside the repository "
                    "or set THROWLAB_SHARED")
    from throwlab.formats.xio_csv import read_xio_csv
    rec = read_xio_csv(XIO_SAMPLE)
    rule = direction_coverage(rec.mag_ut - (rec.mag_ut.max(axis=0) + rec.mag_ut.min(axis=0)) / 2)
    assert 0.1 < rule < 0.12  # the coarse first test passes (min–max stretches the part seen) ...
    with pytest.raises(CalibrationError, match="does not converge"):  # ... the fit does not settle
        fit_magnetometer([rec])
    assert len(find_still_windows(rec)) == 6  # it rests on a table between handling moves ...
    with pytest.raises(CalibrationError, match="no rotation found"):  # ... none of which is 7200°
        fit_gyroscope([rec], ANGLE)
    with pytest.raises(CalibrationError, match="no still window with the sensor's"):
        fit_accelerometer([rec])


def test_coverage_measure_reference_values():
    rng = np.random.default_rng(0)
    u = rng.normal(size=(200_000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert direction_coverage(u) == pytest.approx(1 / 3, abs=3e-3)
    assert direction_coverage(u[u[:, 2] > 0]) == pytest.approx(1 / 12, abs=3e-3)
    band = u[np.abs(u[:, 2]) < np.sin(np.radians(33.2))]
    assert direction_coverage(band) == pytest.approx(0.1, abs=3e-3)
    phi = rng.uniform(0, 2 * np.pi, 1000)
    assert direction_coverage(np.column_stack([np.cos(phi), np.sin(phi), np.full_like(phi, 0.3)])) < 1e-12


# ------------------------------------------------------------------------------------------ JSON file
def _cal_strategy():
    # offsets a calibration.json accepts (calibration_json.MAX_ABS_OFFSET): ±30 in SI is 1719 °/s, 3.1 g, 30 µT
    plausible = st.tuples(st.lists(st.floats(-0.2, 0.2), min_size=9, max_size=9),
                          st.lists(st.floats(-30, 30), min_size=3, max_size=3),
                          ).map(lambda t: SensorCalibration(np.array(t[1]), np.eye(3) + np.array(t[0]).reshape(3, 3)))
    section = st.one_of(st.none(), plausible)
    return st.builds(ImuCalibration, section, section, section)


@settings(max_examples=50, deadline=None)
@given(cal=_cal_strategy())
def test_json_round_trip(cal):
    obj = json.loads(format_calibration_json(imu_calibration_to_json(cal, {"gyroscope": {"date_utc": "x"}})))
    back = parse_imu_calibration(obj, "cal.json")
    for name in ("gyroscope", "accelerometer", "magnetometer"):
        a, b = getattr(cal, name), getattr(back, name)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_allclose(b.offset, a.offset, rtol=1e-11, atol=1e-12)
            np.testing.assert_allclose(b.matrix, a.matrix, rtol=1e-11, atol=1e-12)


def test_json_file_units_and_defaults():
    obj = {"gyroscope": {"offset_dps": [1.0, 0.0, 0.0]}, "accelerometer": {"offset_g": [0.0, 0.1, 0.0]},
           "magnetometer": {"matrix": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]}}
    cal = parse_imu_calibration(obj, "cal.json")
    np.testing.assert_allclose(cal.gyroscope.offset, [DEG, 0, 0])
    np.testing.assert_allclose(cal.accelerometer.offset, [0, 0.1 * STANDARD_GRAVITY_MPS2, 0])
    np.testing.assert_array_equal(cal.gyroscope.matrix, np.eye(3))
    np.testing.assert_array_equal(cal.magnetometer.offset, np.zeros(3))
    text = format_calibration_json(imu_calibration_to_json(cal))
    assert '"offset_dps": [1.0, 0.0, 0.0]' in text and "[2.0, 0.0, 0.0]" in text


def test_bundle_calibration():
    one = imu_calibration_to_json(ImuCalibration(gyroscope=SensorCalibration(np.ones(3) * DEG, np.eye(3) * 1.01)))
    out = parse_bundle_calibration(json.dumps({"forearm": one}).encode())
    assert set(out) == {"forearm"}
    np.testing.assert_allclose(out["forearm"].gyroscope.offset, DEG)
    assert out["forearm"].accelerometer is None
    assert parse_bundle_calibration(b"{}") == {}


GOOD = {"gyroscope": {"offset_dps": [0, 0, 0], "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}}


@pytest.mark.parametrize("imu, expected", [
    ({"gyroscope": {"matrix": [[1, 0, 0], [0, 1, 0]]}},
     'calibration.json, field "forearm.gyroscope.matrix": must be 3 lists of 3 numbers'),
    ({"gyroscope": {"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, "1"]]}},
     'calibration.json, field "forearm.gyroscope.matrix": must be 3 lists of 3 numbers'),
    ({"accelerometer": {"matrix": [[1, 2, 3], [2, 4, 6], [0, 0, 1]]}},
     'calibration.json, field "forearm.accelerometer.matrix": the matrix is singular'),
    ({"magnetometer": {"offset_ut": [1, 2]}},
     'calibration.json, field "forearm.magnetometer.offset_ut": must be a list of 3 numbers (µT)'),
    ({"gyroscope": {"offset_dps": [1, True, 2]}},
     'calibration.json, field "forearm.gyroscope.offset_dps": must be a list of 3 numbers (°/s)'),
    ({"gyroscope": {"offset": [1, 1, 2]}},
     'calibration.json, field "forearm.gyroscope.offset": unknown key (did you mean "offset_dps"?)'),
    ({"gyroscop": GOOD["gyroscope"]},
     'calibration.json, field "forearm.gyroscop": unknown section (did you mean "gyroscope"?)'),
    ({"gyroscope": [1, 2, 3]}, 'calibration.json, field "forearm.gyroscope": must be an object'),
    ({"fit": []}, 'calibration.json, field "forearm.fit": must be an object'),
    ([], 'calibration.json, field "forearm": must be an object'),
])
def test_bad_fields_are_named(imu, expected):
    with pytest.raises(InputError) as e:
        parse_bundle_calibration(json.dumps({"upper_arm": GOOD, "forearm": imu}).encode())
    assert str(e.value).startswith(expected)


def test_non_finite_numbers_are_refused():
    content = b'{"upper_arm": {"gyroscope": {"matrix": [[1, 0, 0], [0, NaN, 0], [0, 0, 1]]}}}'
    with pytest.raises(InputError, match='field "upper_arm.gyroscope.matrix": must be 3 lists of 3 numbers'):
        parse_bundle_calibration(content)


@pytest.mark.parametrize("content, expected", [
    (b'{"upper_arm": {}, \n "forarm": {}}', 'field "forarm": unknown IMU (did you mean "forearm"?)'),
    (json.dumps(GOOD).encode(), "looks like one IMU's calibration"),
    (b'{"upper_arm": {}\n,,}', "calibration.json, line 2: not valid JSON"),
    (b"[1]", "calibration.json: must be an object"),
])
def test_bad_bundle_files(content, expected):
    with pytest.raises(InputError, match=re.escape(expected)):
        parse_bundle_calibration(content)


# ------------------------------------------------------------------------------ recovery over many sensors
def _recovery_table(n: int = 20) -> None:
    """Print the largest recovery errors over ``n`` random sensors (seed 1000 + i), per fit."""
    g, gb, a, ab, m, mo, mm = [], [], [], [], [], [], []
    for i in range(n):
        truth = random_calibration_truth(1000 + i)
        gf = fit_gyroscope(simulate_gyro_calibration(truth, seed=i), ANGLE)
        g.append(np.abs(gf.scale / np.diag(truth.gyroscope.matrix) - 1).max() * 100)
        gb.append(np.abs(gf.calibration.offset - truth.gyroscope.offset).max() / DEG)
        af = fit_accelerometer([simulate_accel_calibration(truth, seed=i)])
        ab.append(np.abs(af.calibration.offset - truth.accelerometer.offset).max() / MG)
        a.append(np.abs(np.diag(af.calibration.matrix) / np.diag(truth.accelerometer.matrix) - 1).max() * 100)
        mf = fit_magnetometer([simulate_mag_calibration(truth, seed=i)])
        m.append(mf.residual_pct)
        mo.append(np.abs(mf.calibration.offset - truth.magnetometer.offset).max())
        mm.append(np.abs(mf.calibration.matrix * 48.0 / mf.field_strength_ut
                         - polar_factor(truth.magnetometer.matrix)).max())
    print(f"over {n} random sensors (worst case, median):")
    for name, v, unit, bound in [("gyro scale error", g, "%", "0.2 %"), ("gyro bias error", gb, "°/s", "0.01 °/s"),
                                 ("accel bias error", ab, "mg", "1 mg"),
                                 ("accel scale error", a, "%", ""), ("mag field-norm residual", m, "%", "1 %"),
                                 ("mag offset error", mo, "µT", ""), ("mag soft-iron error (elementwise)", mm, "", "")]:
        print(f"  {name:<36} max {max(v):.5f} {unit:<3} median {np.median(v):.5f}   bound {bound}")


if __name__ == "__main__":
    _recovery_table()
