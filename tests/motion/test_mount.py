"""Strap slip (motion/mount.py): the elbow's 2-DOF constraint, analytically and against the simulator's exact
truth — slips of either sensor about its long axis and about transverse axes, 3–15°, at 1 kHz and 250 Hz,
clean sessions with the set and rest postures varying from throw to throw, a gyro scale error, a slip during
a throw, two slips, a left arm.

The broad evaluation behind the numbers in mount.py's docstring (every axis, size, rate; many seeds):

    .venv/bin/python tests/motion/test_mount.py --seeds 2,3 --clean-seeds 20

``THROWLAB_MOUNT_SEEDS=5`` runs the clean-session test over that many seeds per rate (default 4).
"""

from __future__ import annotations

import functools
import os
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from throwlab.motion import pipeline, simulate
from throwlab.motion.alignment import align_imu
from throwlab.motion.attitude import strapdown
from throwlab.motion.handedness import mirror_arm
from throwlab.motion.mount import (OBSERVABLE, ImuAtStills, MountCheck, MountSettings, _columns, _jacobian,
                                   _mounts, _Samples, mount_check, thinned_strapdown)
from throwlab.motion.recording import ArmRecording, ImuRecording
from throwlab.motion.segmentation import session_layout
from throwlab.motion.simulate import SimulationSettings, StrapSlip, min_jerk, simulate_session

IMUS = ("upper_arm", "forearm")
AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0), "XY": (1.0, 1.0, 0.0),
        "YZ": (0.0, 1.0, 1.0), "XZ": (1.0, 0.0, 1.0)}
UNSEEN_AXIS = {"upper_arm": 0, "forearm": 2}   # the elbow's angles cannot see: the flexion axis X_um, pronation's Z_fm
N_SEEDS = int(os.environ.get("THROWLAB_MOUNT_SEEDS", "4"))
POSTURE_SD_DEG = 4.0   # set and rest postures vary by this much per joint angle from throw to throw


# ------------------------------------------------------------------------------------------------ sessions
def _jittered_script(sd_deg: float, seed: int) -> type:
    """A MotionScript whose set and rest postures vary from throw to throw (the simulator repeats them exactly;
    a thrower does not): every move of a set/rest joint angle to its set (1.5 s) or rest (1.0 s) target gets
    N(0, sd_deg) added."""
    rng = np.random.default_rng(10_000 + seed)

    class Jittered(simulate.MotionScript):
        def to(self, dof: str, t0: float, dur: float, value: float) -> None:
            if dof in simulate.SET and dur in (1.5, 1.0):
                value = value + float(rng.normal(0.0, sd_deg))
            super().to(dof, t0, dur, value)

    return Jittered


def _no_throw_truth(index, plan, script, athlete, settings, t_s) -> dict:
    """Stand-in for the simulator's per-throw truth (rates on a 20 kHz grid, exact loads: ~90 % of a session's
    cost), which the mount check does not use; the recording is the same (that truth draws no random numbers)."""
    return {"index": index, "start_s": plan.start_s - 0.3, "end_s": plan.end_s + 0.3}


@functools.cache
def _session(fs_hz: float, seed: int, slip: tuple | None = None, n_throws: int = 4,
             posture_sd_deg: float = POSTURE_SD_DEG, handedness: str = "right", throw_truth: bool = False
             ) -> simulate.SimulatedSession:
    """A simulated session (cached); ``slip``: (imu, axis name, angle °[, time_s, duration_s])."""
    strap = None
    if slip is not None:
        imu, axis, angle, *when = slip
        strap = StrapSlip(imu=imu, angle_deg=angle, axis_seg=AXES[axis], **dict(zip(("time_s", "duration_s"), when)))
    settings = SimulationSettings(fs_hz=fs_hz, n_throws=n_throws, seed=seed, strap_slip=strap, handedness=handedness)
    script, truth = simulate.MotionScript, simulate._truth_throw
    try:
        if posture_sd_deg:
            simulate.MotionScript = _jittered_script(posture_sd_deg, seed)
        if not throw_truth:
            simulate._truth_throw = _no_throw_truth
        return simulate_session(settings)
    finally:
        simulate.MotionScript, simulate._truth_throw = script, truth


def check_inputs(rec: ArmRecording, trim_s: float = 0.1):
    """What the pipeline has for the mount check (right-arm data): the stills from the alignment posture on,
    their mean times, and per IMU its gyro, still means, gyro-propagated still attitudes and trial alignment.
    Returns (t_s, stills, still_t_s, upper_arm, forearm, layout)."""
    fs = rec.upper_arm.fs_hz
    trim = int(round(trim_s * fs))
    layout = session_layout(rec)
    stills = layout.stills[layout.stills.index(layout.neutral):]
    means = {name: pipeline._still_means(imu, stills, trim)
             for name, imu in (("upper_arm", rec.upper_arm), ("forearm", rec.forearm))}
    R_seg_imu = {}
    for name, m in means.items():
        reps = layout.reps
        gyr = m.imu.gyr_rps[reps.i0:reps.i1] - pipeline._bias_series(m, layout.neutral, layout.neutral_after,
                                                                     reps.i0, reps.i1)
        R_seg_imu[name] = align_imu(m.imu.acc_mps2[pipeline._interior(layout.neutral, trim)],
                                    m.imu.t_s[reps.i0:reps.i1], gyr).R_seg_imu
    R_still = pipeline._gyro_attitudes_at_stills(tuple(means.values()), stills, tuple(R_seg_imu.values()))
    imus = {name: ImuAtStills(m.imu.gyr_rps, m.imu.acc_mps2, m.gyr_rps, np.stack(R), R_seg_imu[name])
            for (name, m), R in zip(means.items(), R_still)}
    return rec.t_s, stills, means["upper_arm"].t_s, imus["upper_arm"], imus["forearm"], layout


def _check(rec: ArmRecording, settings: MountSettings = MountSettings()):
    t_s, stills, still_t_s, ua, fa, layout = check_inputs(rec)
    return mount_check(t_s, stills, still_t_s, ua, fa, settings), stills, ua, fa, layout


def _observable(imu: str, axis: str, angle_deg: float) -> float:
    """The size of a slip's part the elbow's angles see (upper arm: about Y, Z; forearm: about X, Y)."""
    u = np.asarray(AXES[axis]) / np.linalg.norm(AXES[axis]) * angle_deg
    return float(np.linalg.norm(np.delete(u, UNSEEN_AXIS[imu])))


def _error_deg(R_est: np.ndarray, R_true: np.ndarray) -> float:
    """The angle of a mount estimate's error, degrees."""
    return float(np.degrees(Rotation.from_matrix(R_est @ R_true.T).magnitude()))


def _slip_motion(stills, t_s, t_slip: float, duration_s: float) -> int:
    """The motion (after still g) that holds a slip's middle."""
    mid = t_slip + duration_s / 2
    return next(g for g in range(len(stills) - 1) if t_s[stills[g + 1].i0] > mid)


def _turned(imu: ImuRecording, t0_s: float, duration_s: float, rotvec_imu: np.ndarray) -> ImuRecording:
    """The sensor turned on its segment by ``rotvec_imu`` (rad, its own frame), smoothly (minimum jerk) over
    [t0, t0 + duration]: readings rotated into the turned frame, the turn's own rate added to the gyro."""
    x = np.clip((imu.t_s - t0_s) / duration_s, 0.0, 1.0)
    s, ds, _ = min_jerk(x)
    W = Rotation.from_rotvec(s[:, None] * rotvec_imu).as_matrix()
    rot = lambda v: np.einsum("nji,nj->ni", W, v)  # noqa: E731  Wᵀ v per sample
    inside = (imu.t_s > t0_s) & (imu.t_s < t0_s + duration_s)
    gyr = rot(imu.gyr_rps) + np.where(inside, ds / duration_s, 0.0)[:, None] * rotvec_imu
    return ImuRecording(imu.t_s, gyr, rot(imu.acc_mps2), None if imu.mag_ut is None else rot(imu.mag_ut))


# ------------------------------------------------------------------------------------ 1. analytic motion
def test_thinned_strapdown_is_the_strapdown_at_its_samples():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, 1203))          # uneven sampling
    gyr = rng.normal(0.0, 8.0, (1203, 2, 3))                   # two IMUs, fast and rough, rad/s
    R0 = Rotation.random(2, random_state=4).as_matrix()
    full = strapdown(t, gyr, R0)
    for step in (1, 2, 8, 16):
        thin = thinned_strapdown(t, gyr, R0, step)
        assert thin.shape == ((1202 // step) + 1, 2, 3, 3)
        np.testing.assert_allclose(thin, full[::step][:thin.shape[0]], atol=1e-12)


def test_the_fits_jacobian_is_the_derivative_of_the_elbow_constraint():
    """d(X_um · Z_fm) for a mount turned by exp(δ) about each observable component, and for a relative heading
    turned about the vertical, against central differences, at random relative attitudes, verticals, mounts,
    corrections and headings."""
    rng = np.random.default_rng(5)
    R12 = Rotation.random(50, random_state=6).as_matrix()
    up = rng.normal(size=(50, 3))
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    S = _Samples(R12, np.ones(50), np.arange(50.0), np.ones(50, dtype=int),
                 np.ascontiguousarray(np.swapaxes(R12, 1, 2)), np.zeros((0, 2, 3)), np.zeros((0, 2, 3, 3)),
                 np.array([0.0, 50.0]), up, np.ones(50, dtype=int), np.zeros(0, dtype=int), np.zeros((0, 2, 3)),
                 np.zeros((0, 2, 3, 3)))
    A0 = {name: Rotation.random(random_state=7 + k).as_matrix() for k, name in enumerate(IMUS)}
    mounts = _mounts(rng.normal(0.0, 0.1, (1, 4)), A0, np.array([0.0, 0.2]))
    z, x, d_eps = _columns(S, mounts, 0, 50, 0)
    J = _jacobian(z, x)
    for j, (name, axis) in enumerate(OBSERVABLE):
        side = []
        for h in (1e-6, -1e-6):
            turned = dict(mounts)
            turned[name] = Rotation.from_rotvec(h * np.eye(3)[axis]).as_matrix() @ mounts[name]
            side.append(_columns(S, turned, 0, 50, 0)[0][:, 0])
        np.testing.assert_allclose(J[:, j], (side[0] - side[1]) / 2e-6, atol=1e-7)
    side = [_columns(S, {**mounts, "eps": np.array([0.0, 0.2 + h])}, 0, 50, 0)[0][:, 0] for h in (1e-6, -1e-6)]
    np.testing.assert_allclose(d_eps, (side[0] - side[1]) / 2e-6, atol=1e-7)
    # the heading is a turn of the forearm sensor about the vertical: R_12 exp(ε ŭ)
    plain = {**mounts, "eps": None}
    turned_R12 = R12 @ Rotation.from_rotvec(0.2 * up).as_matrix()
    S2 = replace(S, R_12=turned_R12, R_21=np.ascontiguousarray(np.swapaxes(turned_R12, 1, 2)))
    np.testing.assert_allclose(_columns(S, mounts, 0, 50, 0)[0], _columns(S2, plain, 0, 50, 0)[0], atol=1e-12)
    np.testing.assert_allclose(_columns(S, mounts, 0, 50, 0)[1], _columns(S2, plain, 0, 50, 0)[1], atol=1e-12)


def test_the_elbow_cannot_see_a_turn_about_the_flexion_or_the_pronation_axis_but_sees_the_others():
    """R_um_fm = Rx(f) Rz(p): a sensor turned about the upper arm's X reads as flexion, one about the forearm's
    Z as pronation — X_um · Z_fm stays exactly 0 — while the four other components change it by
    sin p·v_x + cos p·v_y − cos f·u_y − sin f·u_z to first order (u, v: the slips of the upper-arm and forearm
    sensors in their segment frames; R_um_fm seen = exp(u)ᵀ R exp(v))."""
    rng = np.random.default_rng(8)
    f, p = rng.uniform(-0.3, 2.1, 200), rng.uniform(-1.2, 1.2, 200)
    R = Rotation.from_euler("XZ", np.stack([f, p], axis=1)).as_matrix()
    big = rng.uniform(-0.5, 0.5, (2, 200))
    Rx = Rotation.from_rotvec(np.stack([big[0], 0 * f, 0 * f], axis=1)).as_matrix()
    Rz = Rotation.from_rotvec(np.stack([0 * f, 0 * f, big[1]], axis=1)).as_matrix()
    np.testing.assert_allclose((np.swapaxes(Rx, 1, 2) @ R @ Rz)[:, 0, 2], 0.0, atol=1e-15)
    u, v = rng.normal(0.0, 1e-4, (200, 3)), rng.normal(0.0, 1e-4, (200, 3))
    seen = np.swapaxes(Rotation.from_rotvec(u).as_matrix(), 1, 2) @ R @ Rotation.from_rotvec(v).as_matrix()
    linear = np.sin(p) * v[:, 0] + np.cos(p) * v[:, 1] - np.cos(f) * u[:, 1] - np.sin(f) * u[:, 2]
    np.testing.assert_allclose(np.arcsin(seen[:, 0, 2]), linear, atol=1e-7)


# ------------------------------------------------------------------------- 2. the simulator's exact truth
@pytest.mark.parametrize("fs_hz,seed", [(250.0, s) for s in range(N_SEEDS)] + [(1000.0, 100 + s) for s in range(2)])
def test_clean_sessions_with_varying_postures_raise_no_slip(fs_hz, seed):
    chk, stills, ua, fa, _ = _check(_session(fs_hz, seed).recording)
    assert chk.slips == ()
    assert not chk.motion_suspect.any()
    assert chk.noise_deg < 0.3
    for name, imu in (("upper_arm", ua), ("forearm", fa)):
        np.testing.assert_array_equal(chk.R_seg_imu[name], np.broadcast_to(imu.R_seg_imu, (len(stills), 3, 3)))
    assert np.all(np.abs(chk.still_off_hinge_deg) < 1.0)   # the model arm has none; alignment errors ~0.3°


SLIPS = [("forearm", "X", 8.0, 1000.0), ("forearm", "Y", 3.0, 250.0), ("forearm", "Z", 15.0, 1000.0),
         ("forearm", "XY", 15.0, 1000.0), ("forearm", "YZ", 8.0, 250.0), ("forearm", "XZ", 15.0, 250.0),
         ("upper_arm", "X", 8.0, 250.0), ("upper_arm", "Y", 8.0, 1000.0), ("upper_arm", "Z", 3.0, 250.0),
         ("upper_arm", "YZ", 15.0, 250.0), ("upper_arm", "XZ", 15.0, 1000.0)]


@pytest.mark.parametrize("imu,axis,angle,fs_hz", SLIPS)
def test_a_slip_is_found_on_its_sensor_sized_and_realigned(imu, axis, angle, fs_hz):
    sim = _session(fs_hz, 2, (imu, axis, angle))
    chk, stills, ua, fa, _ = _check(sim.recording)
    fault = sim.truth["faults"]["strap_slip"]
    t_s = sim.recording.t_s
    assert len(chk.slips) == 1
    slip = chk.slips[0]
    assert slip.imu == imu
    first, last = slip.possible_after_stills
    assert first <= slip.after_still <= last
    assert first <= _slip_motion(stills, t_s, fault["time_s"], 0.3) <= last
    assert slip.between_s[0] <= fault["time_s"] + 0.15 <= slip.between_s[1]
    assert abs(slip.angle_deg - angle) <= 0.2 + 0.02 * angle
    seen = _observable(imu, axis, angle)            # what the elbow's angles see; the rest from its position
    assert (slip.step_rms_deg > 0) == (seen > 0)
    # re-aligned from the slip on: as good as the trial's alignment was before it
    trial = {"upper_arm": ua.R_seg_imu, "forearm": fa.R_seg_imu}
    true_before = {name: np.asarray(sim.truth["alignment"][name]["R_seg_imu"]) for name in IMUS}
    true_after = {**true_before, imu: np.asarray(fault["R_seg_imu_after"])}
    before_err = _error_deg(trial[imu], true_before[imu])
    for k in range(len(stills)):
        for name in IMUS:
            R = chk.R_seg_imu[name][k]
            if k <= slip.after_still or name != imu:
                np.testing.assert_array_equal(R, trial[name])          # untouched before it, and the other sensor
            else:
                assert _error_deg(R, true_after[imu]) <= before_err + 0.3
    # the motions after it fit the re-aligned mounts as well as the ones before fit the trial's
    ok = np.ones(len(stills) - 1, dtype=bool)
    ok[slip.after_still] = False
    assert not chk.motion_suspect[ok].any()


@pytest.mark.parametrize("imu,axis", [("forearm", "Z"), ("upper_arm", "X")])
def test_the_elbows_angles_cannot_see_a_turn_about_the_flexion_or_pronation_axis_its_position_can(imu, axis):
    sim = _session(250.0, 3, (imu, axis, 15.0))
    blind, *_ = _check(sim.recording, MountSettings(use_elbow_position=False))
    assert blind.slips == () and not blind.motion_suspect.any()
    chk, stills, ua, fa, _ = _check(sim.recording)
    assert [(s.imu, s.step_rms_deg) for s in chk.slips] == [(imu, 0.0)]
    rv = chk.slips[0].rotvec_seg_deg[imu]
    assert rv[UNSEEN_AXIS[imu]] == pytest.approx(15.0, abs=0.5)
    assert np.count_nonzero(rv) == 1
    true_after = np.asarray(sim.truth["faults"]["strap_slip"]["R_seg_imu_after"])
    trial = ua.R_seg_imu if imu == "upper_arm" else fa.R_seg_imu
    assert _error_deg(chk.R_seg_imu[imu][-1], true_after) <= \
        _error_deg(trial, np.asarray(sim.truth["alignment"][imu]["R_seg_imu"])) + 0.5


def test_what_an_unseen_slip_does_to_the_rates():
    """The forearm sensor turned about the forearm's long axis changes none of the three rates (they use the
    segments' Z axes and the gyros' rates, and Z_fm does not move); turned about the upper arm's flexion axis,
    elbow extension and pronation stay, internal rotation picks up the arm's transverse rate (Z_um tilts).
    Against the same session without the slip (same noise), on the samples both throws have, both analysed
    without the pipeline's mount check (which re-aligns the upper arm's turn from the elbow's position)."""
    clean_sim = _session(250.0, 5, posture_sd_deg=0.0)
    unchecked = replace(pipeline.AnalysisSettings(), check_mount=False)   # the slip left uncorrected
    clean = pipeline.analyze_session(clean_sim.recording, clean_sim.athlete, unchecked)
    for imu, axis, moved in (("forearm", "Z", ()), ("upper_arm", "X", ("upper_arm_in_ex_dps",))):
        sim = _session(250.0, 5, (imu, axis, 10.0), posture_sd_deg=0.0)
        res = pipeline.analyze_session(sim.recording, sim.athlete, unchecked)
        t_slip = sim.truth["faults"]["strap_slip"]["time_s"]
        after = [j for j, th in enumerate(res.throws) if th.start_s > t_slip]
        assert len(after) == 3 and len(res.throws) == len(clean.throws)
        for j in after:
            a, b = clean.throws[j], res.throws[j]
            _, ia, ib = np.intersect1d(np.round(a.t_s, 6), np.round(b.t_s, 6), return_indices=True)
            assert ia.size > 0.9 * a.t_s.size
            for key in ("upper_arm_in_ex_dps", "elbow_fx_es_dps", "forearm_pn_sn_dps"):
                x, y = getattr(a.rates, key)[ia], getattr(b.rates, key)[ib]
                rel = np.abs(y - x).max() / np.abs(x).max()
                assert (rel > 0.02) if key in moved else (rel < 0.002), (imu, key, rel)


# ------------------------------------------------------------------------------------- 3. harder sessions
def _gyro_scaled(rec: ArmRecording, error: float) -> ArmRecording:
    """The forearm gyro reading (1 + error) × the rate (an uncalibrated scale factor)."""
    f = rec.forearm
    return ArmRecording(rec.upper_arm, ImuRecording(f.t_s, (1.0 + error) * f.gyr_rps, f.acc_mps2, f.mag_ut))


def test_a_gyro_scale_error_raises_the_threshold_not_a_false_alarm():
    """A scale error of the forearm gyro: the strapdown's relative attitude drifts through every motion, the
    constraint's scatter grows, and a spurious step of several degrees fits a little better — the significance
    tests (misfit removed against the scatter) keep it quiet. At 0.3 % (a calibrated sensor) a 5° slip is still
    found on its sensor."""
    chk, *_ = _check(_gyro_scaled(_session(250.0, 6).recording, 0.01))
    assert chk.slips == () and chk.noise_deg > 0.3
    slipped, *_ = _check(_gyro_scaled(_session(250.0, 6, ("upper_arm", "Z", 5.0)).recording, 0.003))
    assert [s.imu for s in slipped.slips] == ["upper_arm"]
    assert slipped.slips[0].angle_deg == pytest.approx(5.0, abs=0.6)


def test_clipped_throws_are_left_to_the_elbows_angles():
    """An accelerometer at ±16 g clips every throw: with the clipped samples marked no throw gives the elbow's
    position (its most telling samples are the clipped ones), the angles still find a slip they see and nothing
    is made up."""
    acc16 = simulate.SensorSpec(range=16.0, noise_density=150e-6, bias_sd=0.002)
    for slip, found in (((("upper_arm", "X", 8.0)), []), (("forearm", "Y", 8.0), ["forearm"])):
        settings = SimulationSettings(fs_hz=250.0, n_throws=4, seed=9, acc=acc16,
                                      strap_slip=StrapSlip(imu=slip[0], angle_deg=slip[2], axis_seg=AXES[slip[1]]))
        rec = simulate_session(settings).recording
        clipped = np.zeros(rec.t_s.size, dtype=bool)
        for imu in (rec.upper_arm, rec.forearm):
            clipped |= (np.abs(imu.acc_mps2) >= 0.999 * 16.0 * 9.80665).any(axis=1)
        assert clipped.any()
        t_s, stills, still_t, ua, fa, _ = check_inputs(rec)
        chk = mount_check(t_s, stills, still_t, ua, fa, acc_clipped=clipped)
        assert np.isnan(chk.motion_elbow_angle_deg).all()
        assert [s.imu for s in chk.slips] == found


def test_throws_that_clip_the_gyro_start_a_new_relative_heading():
    """Professional throws clip a ±2000 °/s gyro: the pipeline recovers the runs, but the still attitudes
    propagated through them lose the sensors' relative heading (their tilt is re-levelled). With the clipped
    samples marked, every motion with one starts a new heading epoch with a free relative heading: the scatter
    stays ~0.1° (2–9° without), a clean session stays quiet and a slip is found."""
    pro = simulate.SensorSpec(range=2000.0, noise_density=0.005, bias_sd=0.5, bias_walk=0.002)
    for slip, found in ((None, []), (StrapSlip(imu="upper_arm", angle_deg=8.0, axis_seg=(0.0, 1.0, 0.0)),
                                     ["upper_arm"])):
        with_jitter = _jittered_script(POSTURE_SD_DEG, 1)
        script, simulate.MotionScript = simulate.MotionScript, with_jitter
        try:
            sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=4, seed=1, gyro=pro, intensity=1.4,
                                                      strap_slip=slip))
        finally:
            simulate.MotionScript = script
        rec, clipped, _ = pipeline._clipping(sim.recording, pipeline.AnalysisSettings())
        gyro = clipped["upper_arm_gyroscope"] | clipped["forearm_gyroscope"]
        acc = clipped["upper_arm_accelerometer"] | clipped["forearm_accelerometer"]
        assert gyro.any()
        t_s, stills, still_t, ua, fa, _ = check_inputs(rec)
        chk = mount_check(t_s, stills, still_t, ua, fa, gyro_clipped=gyro, acc_clipped=acc)
        assert [s.imu for s in chk.slips] == found and chk.noise_deg < 0.2
        if found:
            assert chk.slips[0].angle_deg == pytest.approx(8.0, abs=0.3)
        blind = mount_check(t_s, stills, still_t, ua, fa)
        assert blind.noise_deg > 1.0


def test_a_slip_during_a_throw_makes_that_throw_suspect():
    base = _session(250.0, 7)
    during = base.plans[1].start_s + 1.0                       # late cocking of the second throw
    sim = _session(250.0, 7, ("forearm", "Y", 8.0, during, 0.1))
    chk, stills, _, _, layout = _check(sim.recording)
    throw = stills.index(layout.before[1])                     # the motion after its set position
    assert [s.after_still for s in chk.slips] == [throw]
    assert chk.slips[0].imu == "forearm"
    assert np.flatnonzero(chk.motion_suspect).tolist() == [throw]
    assert chk.motion_misfit_deg[throw] > 2.0


def test_two_slips_of_different_sensors_are_both_found():
    sim = _session(250.0, 4, ("forearm", "Y", 8.0), n_throws=5)
    t2 = sim.plans[2].end_s + 0.8                              # in the still after the third throw
    A_um = np.asarray(sim.truth["alignment"]["upper_arm"]["R_seg_imu"])
    turn_seg = np.radians(6.0) * np.array([0.0, 0.0, 1.0])      # the upper arm's long axis: seen with the elbow bent
    rec = ArmRecording(_turned(sim.recording.upper_arm, t2, 0.3, A_um.T @ turn_seg), sim.recording.forearm)
    chk, stills, ua, fa, _ = _check(rec)
    assert [s.imu for s in chk.slips] == ["forearm", "upper_arm"]
    assert [round(s.angle_deg) for s in chk.slips] == [8, 6]
    assert chk.slips[1].between_s[0] <= t2 + 0.15 <= chk.slips[1].between_s[1]
    true_fm = np.asarray(sim.truth["faults"]["strap_slip"]["R_seg_imu_after"])
    true_um = Rotation.from_rotvec(turn_seg).as_matrix() @ A_um
    assert _error_deg(chk.R_seg_imu["forearm"][-1], true_fm) < 0.4
    assert _error_deg(chk.R_seg_imu["upper_arm"][-1], true_um) < 0.4


def test_a_left_arm_mirrored_as_the_pipeline_does_is_checked_like_a_right_one():
    sim = _session(250.0, 8, ("forearm", "Y", 8.0), handedness="left")
    chk, *_ = _check(mirror_arm(sim.recording))
    assert [s.imu for s in chk.slips] == ["forearm"]
    assert chk.slips[0].angle_deg == pytest.approx(8.0, abs=0.3)


# --------------------------------------------------------------------------------- 4. the function itself
def test_inputs_are_not_modified_and_results_are_frozen():
    t_s, stills, still_t, ua, fa, _ = check_inputs(_session(250.0, 2, ("forearm", "X", 8.0)).recording)
    arrays = lambda: (t_s, still_t, *(getattr(imu, f) for imu in (ua, fa)  # noqa: E731
                                      for f in ("gyr_rps", "acc_mps2", "bias_rps", "R_g_imu", "R_seg_imu")))
    before = [a.copy() for a in arrays()]
    chk = mount_check(t_s, stills, still_t, ua, fa)
    after = arrays()
    for a, b in zip(before, after):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(AttributeError):
        chk.slips = ()  # type: ignore[misc]
    W = len(stills)
    assert isinstance(chk, MountCheck)
    assert chk.still_off_hinge_deg.shape == (W,) and chk.motion_misfit_deg.shape == (W - 1,)
    assert chk.R_seg_imu["forearm"].shape == (W, 3, 3)


def test_too_few_stills_to_tell():
    t_s, stills, still_t, ua, fa, _ = check_inputs(_session(250.0, 2).recording)
    few = lambda imu: replace(imu, bias_rps=imu.bias_rps[:2], R_g_imu=imu.R_g_imu[:2])  # noqa: E731
    chk = mount_check(t_s, stills[:2], still_t[:2], few(ua), few(fa))
    assert chk.slips == () and chk.R_seg_imu["upper_arm"].shape == (2, 3, 3)


# ------------------------------------------------------------------------------ the broad evaluation (CLI)
def _evaluate(seeds: list[int], clean_seeds: int, rates: list[float]) -> None:
    """Every axis × size × sensor × rate over ``seeds``, and clean sessions over ``clean_seeds`` seeds: found,
    on which sensor, where, the angle and re-alignment errors, the false alarms (printed)."""
    rows = []
    for fs in rates:
        for seed in seeds:
            for imu in IMUS:
                for axis in AXES:
                    for angle in (3.0, 8.0, 15.0):
                        sim = _session(fs, seed, (imu, axis, angle))
                        chk, stills, ua, fa, _ = _check(sim.recording)
                        fault = sim.truth["faults"]["strap_slip"]
                        row = dict(fs=fs, imu=imu, axis=axis, angle=angle, seen=_observable(imu, axis, angle),
                                   n=len(chk.slips))
                        if chk.slips:
                            s = chk.slips[0]
                            first, last = s.possible_after_stills
                            trial = ua.R_seg_imu if imu == "upper_arm" else fa.R_seg_imu
                            row.update(imu_ok=s.imu == imu, angle_err=abs(s.angle_deg - angle),
                                       where_ok=first <= _slip_motion(stills, sim.recording.t_s, fault["time_s"],
                                                                      0.3) <= last,
                                       realign=_error_deg(chk.R_seg_imu[imu][-1], np.asarray(fault["R_seg_imu_after"])),
                                       trial=_error_deg(trial, np.asarray(sim.truth["alignment"][imu]["R_seg_imu"])))
                        rows.append(row)
                        print(row, flush=True)
        alarms = [_check(_session(fs, 1000 + s).recording)[0] for s in range(clean_seeds)]
        print(f"{fs:.0f} Hz clean: {sum(bool(a.slips) for a in alarms)} of {clean_seeds} sessions with a false alarm,"
              f" {sum(bool(a.motion_suspect.any()) for a in alarms)} with a suspect motion;"
              f" noise ≤ {max(a.noise_deg for a in alarms):.3f}°")
    for fs in rates:
        for what, pick in (("slips about the axes the elbow's angles cannot see (upper arm X, forearm Z)",
                            lambda r: r["seen"] == 0),
                           ("slips the angles see in part or whole", lambda r: r["seen"] > 0)):
            for angle in (3.0, 8.0, 15.0):
                sel = [r for r in rows if r["fs"] == fs and pick(r) and r["angle"] == angle]
                found = [r for r in sel if r["n"] == 1]
                detail = ""
                if found:
                    worst = {k: max(r[k] for r in found) for k in ("angle_err", "realign", "trial")}
                    detail = (f"; right sensor {sum(r['imu_ok'] for r in found)}, place"
                              f" {sum(r['where_ok'] for r in found)}, angle error ≤ {worst['angle_err']:.2f}°,"
                              f" re-aligned mount error ≤ {worst['realign']:.2f}°"
                              f" (the trial's ≤ {worst['trial']:.2f}°)")
                print(f"{fs:.0f} Hz, {what}, {angle:.0f}°: found {len(found)}/{len(sel)}{detail};"
                      f" more than one slip: {sum(r['n'] > 1 for r in sel)}")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="2,3")
    ap.add_argument("--clean-seeds", type=int, default=20)
    ap.add_argument("--rates", default="1000,250")
    args = ap.parse_args()
    _evaluate([int(s) for s in args.seeds.split(",")], args.clean_seeds, [float(r) for r in args.rates.split(",")])
