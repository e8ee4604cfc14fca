"""Strap slip: a sensor turning on its segment mid-session, detected from the elbow and re-aligned (issue 10.4).

The alignment ``R_seg_imu`` of each IMU comes once from the alignment trial; a strap or sleeve that slips later
turns its sensor on the arm, and every throw after it is analysed with a mount a few degrees off (an 8° turn of
the forearm sensor about X: chain timing 50 ms off; about Y: elbow-varus peak 19 % off; the upper arm's about
its X axis: shoulder-IR torque 12 % off). What the data can and cannot tell, right-arm data:

**A. The elbow's angles: the 2-DOF constraint (used).** ``R_um_fm = Rx(flexion) Rz(pronation)`` (simulate.py's
chain; rotations.py's rates use the same axes), so the forearm's long axis stays perpendicular to the upper
arm's flexion axis: ``X_um · Z_fm = sin γ``, γ a constant of the arm (0 in the model; a real elbow's axes are a
few degrees off square: fitted, held constant). Through the mounts both axes are fixed vectors in their sensors'
frames, and the sensors' relative attitude ``R_imu_um←imu_fm = R_g_imu_umᵀ R_g_imu_fm`` comes from the sensors
alone — at every still from the pipeline's gyro-propagated, accelerometer-levelled attitudes, through every
motion from both gyros strapped down from the still before (bias linear between the still means, as the
pipeline does). No heading reference enters, so it works with or without a magnetometer. Linearised, a slip
``u`` of the upper-arm sensor and ``v`` of the forearm's (rotation vectors in their segment frames; seen
``R_um_fm = exp(u)ᵀ R exp(v)``) moves the off-hinge angle by ``sin p·v_x + cos p·v_y − cos f·u_y − sin f·u_z``
(f flexion, p pronation):
- seen: the forearm sensor about Y, and about X weighted by sin p (only while the forearm is turned from neutral;
  a throw sweeps p from about −40° to +55°, a still at rest does not); the upper-arm sensor about Y, and about its
  long axis weighted by sin f (the elbow bent, as at every set position);
- not seen, exactly, at any posture: the upper-arm sensor about X (reads as flexion: Rx(δ)ᵀRx(f) = Rx(f − δ)) and
  the forearm sensor about Z (reads as pronation): they move the zeros of flexion and pronation;
- weakly seen: the forearm's Y tilt against γ (cos p ≈ 1): a step in it shows, its level does not, so the
  stretch before the first slip is held to the trial's alignment by a small ridge and only steps are estimated.
The fit: Gauss–Newton least squares of the constraint over every still and every motion sample (thinned to
``fit_rate_hz``; weights in seconds), mounts piecewise constant between slips, the motion holding a slip left
out and then split where it fits best (``time_s``). Places: forward selection (the place that fits best, while
it halves the misfit), then backward elimination judged with all other slips in place (one slip must not hide
another): a slip stays if it is ≥ ``min_slip_deg`` and the misfit it removes, as an RMS over the stretch after
it, is ≥ ``noise_factor`` × the session's own scatter about the model — the threshold adapts to the data (a gyro
scale error, soft tissue, a loose elbow raise the scatter), with a documented floor. Which sensor: a step of
one sensor alone that fits about as well as a step of both (misfit ratio ≤ ``attribution_ratio``) while the
other's alone does not; the step is then re-estimated on that sensor alone. A gyro run at its range (even
recovered) spoils the relative attitude from there to the end of its motion, and the still attitudes after it
keep the loss as a relative heading (their tilt is re-levelled): those samples are left out, and every still
and motion after such a motion gets a free relative heading about the vertical (a new "epoch").

**B. The elbow's position (used: it sees what A cannot).** Both sensors are on one rigid chain, so they see the
same elbow acceleration: ``f_um + K_um o_um = R_um←fm (f_fm + K_fm o_fm)``, K = [α×] + [ω×]², o the vector from
each sensor to the elbow in its own frame — Seel, Schauer & Raisch's (2012) joint-position estimate, linear in
(o_um, o_fm) once the relative attitude is known; per fast motion (a throw: ω up to 50 rad/s), to ~1 mm in the
simulator. A slip pivots the sensor, so o turns with it in the sensor's frame: about the upper arm's X by the
slip itself (o_um runs ~13 cm along the arm), about the forearm's Z through the forearm sensor's distance from
the long axis (~3 cm: a sensor on the skin is always off it). The angle of o about those two axes, per throw,
with A's mounts, steps at such a slip (``motion_elbow_angle_deg``); a step is kept when ≥ max(min_slip_deg,
``elbow_min_shift_m`` / lever) and ≥ noise_factor × its standard error from the throws' own scatter. Only
throws without a clipped sample are used (``gyro_clipped``, ``acc_clipped``): the clipped ones are the fit's
most telling samples.

**Not used: the gravity direction in the segment frame at comparable postures.** It cannot tell a slip from a
change of posture: with 4° of variability per joint angle between throws (the simulator repeats its set and
rest postures exactly; a thrower does not), the segment-frame gravity of consecutive set positions differs by
up to 13° on clean sessions (rest: 7°), and an 8° slip changes it by 3–16°. For the components A cannot see it
confounds with exactly the posture variables they are (flexion, pronation). **Subsumed: the hinge axis from the
gyros.** Seel et al.'s ``|ω1 × j1| = |ω2 × j2|`` holds for a 1-DOF hinge, not with pronation; its 2-DOF form
``(ω_fm − ω_um) · (j1 × j2) = 0`` (Laidig, Müller & Seel 2017) is the time derivative of A's constraint, which
is fitted here on the integrated relative attitude (pinned at every still, no differentiated noise). A's
per-stretch fit is that estimate of j1 = R_seg_imu_umᵀ e_x and j2 = R_seg_imu_fmᵀ e_z: they move only when a
sensor slipped.

What stays unseen, and what it does (against the simulator's truth, the throws after an 8° slip at 1 kHz; the
rates also in tests/motion/test_mount.py): a slip under min_slip_deg (2°: up to ~5 % on the elbow-varus and
shoulder-IR torque peaks, < 0.5 % on the rates); a forearm turn about its long
axis smaller than elbow_min_shift_m / lever (~3.3° for a sensor 3.5 cm off the axis), or any turn A cannot see
when no clean throw is on both sides of it (every throw clipped, too slow, the last throw). About the forearm's
long axis the three rates, chain timing and the wrist path do not change at all (they use the segments' Z axes
and the gyros' rates; < 0.2 % of the peak after a 10° twist); the loads move through the sensor's lever arm
(elbow varus 1.8 % at 8°). About the upper arm's flexion axis, elbow extension and pronation rates stay exact,
internal rotation picks up sin δ of the arm's transverse rate (nRMSE 0.5 %, peak 1.2 % at 8°), shoulder-IR
torque 12 %, the elbow and wrist paths tilt by δ (3–4 cm).

Measured (``.venv/bin/python tests/motion/test_mount.py --seeds 2,3 --clean-seeds 20``: 4 throws, set and rest
postures varying 4° per joint angle, both sensors, segment axes X Y Z XY YZ XZ, 3/8/15°, 1 kHz and 250 Hz:
144 slipped and 40 clean sessions): no false alarm or suspect motion in the 40 clean sessions (the closest a
clean session came to a flag: 0.32 of A's tests, 0.26 of B's); every slip of 8° and 15° found, on the right
sensor, at the right place, its angle within 0.3°, the re-aligned mount within 0.45° of the truth (the trial's own
alignment error: ≤ 0.27°); of the 3° slips, 39 of 40 with a part A sees and all of the upper arm's about X found,
none of the forearm's about its long axis (below B's 3.3° floor there). A's scatter: 0.02–0.15°. Robustness: a
0.3 % gyro scale error raises it to ~0.25° (5–8° slips all found, on the right sensor, within 0.45°); 1 % to
0.7–1.8° (no false alarm — B's closest 0.51 — but sizes and sensors unreliable: calibrate the gyro scale); an
accelerometer at ±16 g clips every throw, so B sees nothing (no false alarm, marked or not) and A still finds
its slips; professional throws clipping a ±2000 °/s gyro (recovered by the pipeline, marked in
``gyro_clipped``): scatter ~0.1° with the heading epochs, 2–9° without, slips the angles see still found.
Time: 0.1–0.2 s a session (4 throws, 250 Hz–1 kHz).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ._rows import cross, row_norm
from .attitude import _HAMILTON, _bilinear_apply, _increment_quats, _prefix_product_c, _quat_matrices
from .segmentation import Window
from .sensor_position import elbow_from_sensors

IMUS = ("upper_arm", "forearm")
E_X = np.array([1.0, 0.0, 0.0])
E_Z = np.array([0.0, 0.0, 1.0])
#: the four observable components of the two mounts: (imu, segment axis) — the upper arm's Y and Z, the
#: forearm's X and Y (the upper arm's X is the flexion axis, the forearm's Z the pronation axis)
OBSERVABLE = (("upper_arm", 1), ("upper_arm", 2), ("forearm", 0), ("forearm", 1))
_OF = {"upper_arm": np.array([True, True, False, False]), "forearm": np.array([False, False, True, True]),
       None: np.ones(4, dtype=bool)}
_STEP_RIDGE = 1e-3   # relative to the ridge on stretch 0


@dataclass(frozen=True)
class MountSettings:
    """Strap-slip detection and re-alignment.

    min_slip_deg: the smallest slip flagged, whatever the data (a 2° slip moves the rates by < 0.5 %, the
    elbow-varus and shoulder-IR torque peaks by up to ~5 %; clean sessions reach 1.5° by chance).
    noise_factor: a slip must also remove misfit of the elbow constraint of an RMS of at least noise_factor ×
    the session's own scatter about the fitted model (``noise_deg``) over the stretch after it, so a noisier
    recording (soft tissue, a gyro scale error, a loose elbow model) needs a larger slip.
    fit_rate_hz: the relative attitude during the motions is fitted at about this rate (a power-of-two
    thinning of the samples; the strapdown itself uses every sample).
    max_slips: at most this many slips are looked for; min_motion_s: every stretch after a slip must hold at
    least this much motion (s) to fix its mounts (two slips with only stills between them cannot be told
    apart from one).
    min_misfit_deg: a motion whose RMS misfit is above max(min_misfit_deg, noise_factor × noise) is suspect
    (``MountCheck.motion_suspect``): a sensor moved during it (clean throws: ≤ 0.3°).
    use_elbow_position: also look for turns about the axes the elbow's angles cannot see (the upper arm's X,
    the forearm's Z) in the elbow's position in each sensor's frame, per fast motion; elbow_min_rate_dps: a
    motion is used for it when a gyro reaches this rate (a throw: the fit needs large ω² and α), over
    ± elbow_window_s about its peak rate (the rest of the motion adds little but time);
    elbow_min_lever_m: … and when the elbow lies at least this far from the unseen axis in the sensor's frame;
    elbow_max_se_deg: … and its angle about it is this certain; elbow_min_shift_m: a step there must also move
    the elbow by this much in the sensor's frame (the forearm sensor sits only ~3 cm off its long axis: its
    angle there is 4× noisier than the upper arm's); the step tests are min_slip_deg and noise_factor, with the
    step's standard error from the motions' own scatter.
    attribution_ratio: a slip is put on one sensor when a step of that sensor alone leaves at most this many
    times the misfit a step of both leaves, and the other sensor's alone does not; otherwise ``imu`` is None.
    ambiguity_share: other places for the slip whose fit is worse by less than this share of what the slip
    explains are reported as possible too (``MountSlip.possible_after_stills``).
    ridge: weight, as a fraction of the data's, of the prior "the trial's alignment is right" on the stretch
    before the first slip (it pins the one weakly observable combination there: the arm's constant off-hinge
    angle against the forearm's tilt about its Y axis).
    iterations: Gauss–Newton passes.
    """

    min_slip_deg: float = 2.0
    noise_factor: float = 3.0
    fit_rate_hz: float = 50.0
    max_slips: int = 3
    min_motion_s: float = 1.0
    min_misfit_deg: float = 1.0
    use_elbow_position: bool = True
    elbow_min_rate_dps: float = 500.0
    elbow_window_s: float = 0.3
    elbow_min_lever_m: float = 0.015
    elbow_min_shift_m: float = 0.002
    elbow_max_se_deg: float = 1.0
    attribution_ratio: float = 2.0
    ambiguity_share: float = 0.05
    ridge: float = 1e-2
    iterations: int = 4


@dataclass(frozen=True)
class ImuAtStills:
    """One IMU as the pipeline has it once the stills and the alignment are known (right-arm data).

    gyr_rps: (N, 3) raw body rates, rad/s; acc_mps2: (N, 3) specific force, m/s² (both calibrated, as the
    pipeline uses them); bias_rps: (W, 3) the mean rate in each still window (the gyro
    bias there), rad/s; R_g_imu: (W, 3, 3) the attitude in each still window (gyroscope-propagated from the
    alignment posture, re-levelled by the accelerometer); R_seg_imu: (3, 3) the alignment from the trial."""

    gyr_rps: np.ndarray
    acc_mps2: np.ndarray
    bias_rps: np.ndarray
    R_g_imu: np.ndarray
    R_seg_imu: np.ndarray


@dataclass(frozen=True)
class MountSlip:
    """One detected slip, most likely after the end of ``stills[after_still]`` (the mounts switch there).

    possible_after_stills: (first, last): the data fit a slip after any still from ``first`` to ``last`` about
    as well (a still where the slip is invisible, e.g. the forearm's tilt about X with the palm facing in; or
    the stills between two throws, when only the elbow's position saw it); between_s: (end of
    ``stills[first]``, start of ``stills[last + 1]``), s: when it happened; time_s: the best place inside
    that, s (NaN when only the elbow's position saw it).
    imu: the sensor that slipped, or None when the data cannot tell (both mounts are then re-aligned by the
    step that fits best).
    rotvec_seg_deg: per IMU (3,), the slip as a rotation vector in its segment frame, degrees: the four
    components the elbow's angles see, and the one about the upper arm's X or the forearm's Z when the
    elbow's position saw it (else 0). angle_deg: its size (both sensors together).
    step_rms_deg: the RMS of the elbow angles' misfit it removes over the stretch after it (0: seen by the
    elbow's position only); misfit_ratio: per IMU, the session's misfit with a step of that sensor alone over
    the misfit with a step of both (≈ 1: it can be that sensor alone; NaN: position only).
    """

    after_still: int
    between_s: tuple[float, float]
    time_s: float
    possible_after_stills: tuple[int, int]
    imu: str | None
    rotvec_seg_deg: dict[str, np.ndarray]
    angle_deg: float
    step_rms_deg: float
    misfit_ratio: dict[str, float]


@dataclass(frozen=True)
class MountCheck:
    """The mount check of one session (see the module docstring). W: the number of still windows.

    still_off_hinge_deg: (W,) the elbow's rotation not explained by flexion and pronation at each still, with
    the trial's alignment: ``arcsin(X_um · Z_fm)``; still_flexion_deg, still_pronation_deg: (W,) flexion
    and pronation there (R_um_fm = Rx(flexion) Ry(off-hinge) Rz(pronation)).
    motion_misfit_deg: (W−1,) RMS of the off-hinge angle about the fitted model over each motion between two
    stills (motion g: after still g), with the mounts in force at its start: a motion during which a sensor
    moved on the arm misfits. NaN for a motion too short to sample. motion_suspect: (W−1,) bool, the misfit
    is above ``misfit_threshold_deg`` = max(min_misfit_deg, noise_factor × noise_deg).
    noise_deg: the session's RMS scatter of the off-hinge angle about the model (outside the slips' motions);
    step_threshold_deg: the RMS of misfit a slip must remove (noise_factor × noise_deg); min_slip_deg: the
    observable size it must have.
    slips: the detected slips in time order.
    R_seg_imu: per IMU (W, 3, 3), the alignment in force from each still window on (and during the motion
    after it): the trial's until the first slip, re-aligned after each.
    motion_elbow_angle_deg: (W−1, 2) per motion, the angle of the elbow's position about the upper arm's X and
    the forearm's Z in their segment frames (with the mounts in force), NaN where not estimated (slow
    motions): it steps when a sensor turns about the axis the elbow's angles cannot see.
    elbow_imu_m: (W−1, 2, 3) per motion the vector from each sensor (0 upper arm, 1 forearm) to the elbow in
    the sensor's own frame, m (NaN: a slow motion, or one with a clipped sample); elbow_cov_m2: (W−1, 2, 3, 3)
    its covariance (sensor_position.elbow_from_sensors), m². elbow_clipped_imu_m, elbow_clipped_cov_m2: the same
    for the fast motions with a clipped sample, estimated without those samples (NaN elsewhere; not used for
    slips: leaving out a throw's fastest samples moves its estimate).
    """

    still_off_hinge_deg: np.ndarray
    still_flexion_deg: np.ndarray
    still_pronation_deg: np.ndarray
    motion_misfit_deg: np.ndarray
    motion_suspect: np.ndarray
    misfit_threshold_deg: float
    noise_deg: float
    step_threshold_deg: float
    min_slip_deg: float
    slips: tuple[MountSlip, ...]
    R_seg_imu: dict[str, np.ndarray]
    motion_elbow_angle_deg: np.ndarray
    elbow_imu_m: np.ndarray
    elbow_cov_m2: np.ndarray
    elbow_clipped_imu_m: np.ndarray
    elbow_clipped_cov_m2: np.ndarray


# ------------------------------------------------------------------------------------------------ the data
@dataclass(frozen=True)
class _Samples:
    """Relative attitudes R_imu_um←imu_fm (M, 3, 3), weights (M,) s, times (M,) s and where each lies (M,):
    2k in still k, 2g + 1 in the motion between stills g and g + 1 (time order)."""

    R_12: np.ndarray
    w_s: np.ndarray
    t_s: np.ndarray
    pos: np.ndarray
    R_21: np.ndarray     # (M, 3, 3) the transposes, contiguous
    elbow: np.ndarray    # (W−1, 2, 3) the elbow's position from each sensor, in its frame (NaN: not estimated), m
    elbow_cov: np.ndarray   # (W−1, 2, 3, 3) its covariance, m²
    w_pos: np.ndarray    # (2W−1,) seconds of samples at each position
    up_fm: np.ndarray    # (M, 3) the vertical in the forearm sensor's frame
    epoch: np.ndarray    # (M,) heading epoch: +1 after every motion with a clipped gyro sample (see _fit)
    motion_epoch: np.ndarray  # (W−1,) the epoch of each motion's start
    elbow_clipped: np.ndarray      # (W−1, 2, 3) as elbow, for the fast motions with a clipped sample, without
    elbow_clipped_cov: np.ndarray  # those samples (NaN elsewhere): for the sensors' positions, not for slips


def thinned_strapdown(t_s: np.ndarray, gyr_rps: np.ndarray, R0_g_imu: np.ndarray, step: int,
                      q_inc: np.ndarray | None = None) -> np.ndarray:
    """R_g_imu at samples 0, step, 2·step, … (≤ N−1) of :func:`attitude.strapdown` — the same Magnus increments
    composed in blocks of ``step`` (a power of two) instead of one by one, and only those attitudes made into
    matrices. t_s (N,) s; gyr_rps (N, k, 3) bias-corrected rad/s; R0_g_imu (k, 3, 3); q_inc: the increments
    (4, N−1, k) when already computed (the pipeline's heading chain has them), else made here. Returns
    (n, k, 3, 3). On components-first quaternions throughout (attitude's kernels: no scipy Rotation objects)."""
    q = _increment_quats(t_s, gyr_rps) if q_inc is None else q_inc    # (4, N−1, k)
    n_blocks = q.shape[1] // step
    q = q[:, :n_blocks * step].reshape((4, n_blocks, step) + q.shape[2:])
    while q.shape[2] > 1:                                              # pairwise, in order: log₂ step passes
        a, b = q[:, :, 0::2], q[:, :, 1::2]
        q = _bilinear_apply(_HAMILTON, a, b).reshape(a.shape)
    q0 = np.moveaxis(Rotation.from_matrix(R0_g_imu).as_quat(), -1, 0)  # (4, k)
    P = _prefix_product_c(np.concatenate([q0[:, None], q[:, :, 0]], axis=1))
    return np.concatenate([R0_g_imu[None], _quat_matrices(P[:, 1:])])


def _samples(t_s: np.ndarray, stills: Sequence[Window], still_t_s: np.ndarray, ua: ImuAtStills,
             fa: ImuAtStills, fit_rate_hz: float, gyro_clipped: np.ndarray | None, acc_clipped: np.ndarray | None,
             elbow_min_rate_dps: float, elbow_window_s: float,
             increments: dict[tuple[int, int], np.ndarray] | None = None) -> _Samples:
    """Every still's relative attitude, and the motions' from both IMUs strapped down from each still's
    attitude (bias linear in time between the still means, as the pipeline does), thinned; and per motion
    the elbow's position in each sensor's frame (sensor_position.elbow_from_sensors)."""
    fs = (t_s.shape[0] - 1) / max(float(t_s[-1] - t_s[0]), 1e-9)
    step = 2 ** max(0, int(round(np.log2(max(fs / fit_rate_hz, 1.0)))))
    R_s = np.swapaxes(ua.R_g_imu, 1, 2) @ fa.R_g_imu
    W = len(stills)
    elbow, elbow_cov = np.full((max(W - 1, 0), 2, 3), np.nan), np.full((max(W - 1, 0), 2, 3, 3), np.nan)
    elbow_clipped, elbow_clipped_cov = elbow.copy(), elbow_cov.copy()
    parts = []
    epoch = 0
    motion_epoch = np.zeros(max(W - 1, 0), dtype=int)
    for k, s in enumerate(stills):
        parts.append((R_s[k:k + 1], np.array([float(t_s[s.i1 - 1] - t_s[s.i0])]),
                      np.array([0.5 * float(t_s[s.i0] + t_s[s.i1 - 1])]), 2 * k, fa.R_g_imu[k][2][None], epoch))
        if k + 1 == W:
            break
        motion_epoch[k] = epoch
        i0, i1 = s.i1 - 1, stills[k + 1].i0 + 1
        if i1 - i0 <= 2 * step:
            continue
        t = t_s[i0:i1]
        frac = np.clip((t - still_t_s[k]) / max(still_t_s[k + 1] - still_t_s[k], 1e-9), 0.0, 1.0)[:, None]
        gyr = np.stack([imu.gyr_rps[i0:i1] - (imu.bias_rps[k] + frac * (imu.bias_rps[k + 1] - imu.bias_rps[k]))
                        for imu in (ua, fa)], axis=1)
        fast = float(np.max(np.abs(gyr))) >= np.radians(elbow_min_rate_dps)
        q = (increments or {}).get((i0, i1))
        if q is None or q.shape != (4, t.size - 1, 2):
            q = _increment_quats(t, gyr)
        R = thinned_strapdown(t, gyr, np.stack([ua.R_g_imu[k], fa.R_g_imu[k]]), step, q)
        R12, up_fm = np.swapaxes(R[:, 0], 1, 2) @ R[:, 1], R[:, 1, 2, :]
        ok = np.ones(t.size, dtype=bool) if gyro_clipped is None else ~gyro_clipped[i0:i1]
        if fast:
            # the elbow's position needs a fast motion's (a throw's) fastest part at every sample: strapped down
            # again at full rate over ± elbow_window_s about its peak rate, from the thinned attitude before it
            peak = int(np.argmax(row_norm(gyr[:, 0]) + row_norm(gyr[:, 1])))
            half = int(round(elbow_window_s * fs))
            a, b = max(0, (peak - half) // step) * step, min(t.size, peak + half + 1)
            Rw = thinned_strapdown(t[a:b], gyr[a:b], R[a // step], 1, q[:, a:b - 1])
            acc = np.stack([ua.acc_mps2[i0 + a:i0 + b], fa.acc_mps2[i0 + a:i0 + b]], axis=1)
            acc_ok = np.ones(b - a, dtype=bool) if acc_clipped is None else ~acc_clipped[i0 + a:i0 + b]
            args = (t[a:b], gyr[a:b], acc, np.swapaxes(Rw[:, 0], 1, 2) @ Rw[:, 1])
            # only a motion without a clipped sample: the clipped ones are its most telling, and leaving them
            # out makes each throw's estimate lean differently (a false step)
            if ok.all() and acc_ok.all():
                elbow[k], elbow_cov[k] = elbow_from_sensors(*args, ok[a:b])
            else:   # for the sensors' positions only: without the clipped samples (recovered runs strapped down)
                elbow_clipped[k], elbow_clipped_cov[k] = elbow_from_sensors(*args, ok[a:b] & acc_ok)
        # the relative attitude is lost from a motion's first clipped gyro sample on, and the stills after it
        # carry the loss as a relative heading (their tilt is re-levelled): a new epoch
        lost = int(np.argmin(ok)) if not ok.all() else t.size
        n = max(0, (lost - 1) // step)
        parts.append((R12[1:][:n], np.full(n, step / fs), t[step::step][:n], 2 * k + 1, up_fm[1:][:n], epoch))
        epoch += int(not ok.all())
    R12, w = np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    pos = np.concatenate([np.full(p[0].shape[0], p[3]) for p in parts])
    return _Samples(R12, w, np.concatenate([p[2] for p in parts]), pos,
                    np.ascontiguousarray(np.swapaxes(R12, 1, 2)), elbow, elbow_cov,
                    np.bincount(pos, weights=w, minlength=max(2 * W - 1, 1)),
                    np.concatenate([p[4] for p in parts]),
                    np.concatenate([np.full(p[0].shape[0], p[5]) for p in parts]), motion_epoch,
                    elbow_clipped, elbow_clipped_cov)


def _rotvecs(theta: np.ndarray) -> dict[str, np.ndarray]:
    """(…, 4) observable components → per IMU (…, 3) rotation vectors in the segment frames."""
    out = {name: np.zeros(theta.shape[:-1] + (3,)) for name in IMUS}
    for j, (name, axis) in enumerate(OBSERVABLE):
        out[name][..., axis] = theta[..., j]
    return out


def _mounts(theta: np.ndarray, A0: dict[str, np.ndarray], eps: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per IMU (S, 3, 3) ``exp(θ) A0`` for (S, 4) corrections θ, and "eps": the relative heading of each epoch
    (E,) rad (None: 0)."""
    rv = _rotvecs(theta)
    out = {name: Rotation.from_rotvec(rv[name]).as_matrix() @ A0[name] for name in IMUS}
    out["eps"] = eps
    return out


def _turn(u: np.ndarray, angle: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(m, 3) each v (m, 3) or (3,) turned by ``angle`` (m,) about the unit axis u (m, 3) (Rodrigues)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return v * c + cross(u, np.broadcast_to(v, u.shape)) * s + u * (np.sum(u * v, axis=1, keepdims=True) * (1 - c))


def _columns(S: _Samples, mounts: dict[str, np.ndarray], a: int, b: int, s: int
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """For samples a:b with the mounts of stretch s: ``R e_z`` (Z_fm in um) and ``Rᵀ e_x`` (X_um in fm), (b−a, 3)
    each, of R_um_fm = U R_12 exp(ε ŭ) Vᵀ — the only parts of it the constraint needs (R[0, 2] is their common
    element) — with ε the relative heading of the samples' epochs (``mounts["eps"]``) about the vertical ŭ in
    the forearm sensor's frame; and d(X_um · Z_fm)/dε (b−a,), or None without headings."""
    U, V, eps = mounts["upper_arm"][s], mounts["forearm"][s], mounts.get("eps")
    x_fmimu = (S.R_21[a:b].reshape(-1, 3) @ U[0]).reshape(-1, 3)     # X_um in the forearm sensor's frame
    if eps is None or not np.any(eps[S.epoch[a:b]]):
        z_fm = (S.R_12[a:b].reshape(-1, 3) @ V[2]).reshape(-1, 3) @ U.T
        d_eps = None if eps is None else np.sum(x_fmimu * cross(S.up_fm[a:b], np.broadcast_to(V[2], x_fmimu.shape)),
                                                axis=1)
        return z_fm, x_fmimu @ V.T, d_eps
    e, up = eps[S.epoch[a:b]], S.up_fm[a:b]
    z_imu = _turn(up, e, V[2])                                       # Z_fm in the forearm sensor's frame, turned
    z_fm = np.einsum("mij,mj->mi", S.R_12[a:b], z_imu) @ U.T
    x_um = _turn(up, -e, x_fmimu) @ V.T
    return z_fm, x_um, np.sum(x_fmimu * cross(up, z_imu), axis=1)


def _jacobian(z_fm: np.ndarray, x_um: np.ndarray) -> np.ndarray:
    """(M, 4) d(X_um · Z_fm)/d(the four observable components), from ``R e_z`` and ``Rᵀ e_x`` (M, 3) of R_um_fm,
    for mounts turned by U ← exp(δu) U, V ← exp(δv) V: ``δu · (R e_z × e_x) − δv · (e_z × Rᵀ e_x)``."""
    ju = cross(z_fm, E_X)
    jv = -cross(E_Z, x_um)
    return np.stack([ju[:, 1], ju[:, 2], jv[:, 0], jv[:, 1]], axis=1)


# ------------------------------------------------------------------------------------------------- the fit
@dataclass(frozen=True)
class _Fit:
    cuts: tuple[int, ...]    # slips after these stills
    theta: np.ndarray        # (S, 4) observable mount corrections of each stretch, rad
    c: float                 # the arm's constant X_um · Z_fm (sine of its off-hinge angle)
    total: float             # Σ w r² over every sample (a slip's motion split at its best place), rad²·s
    noise: float             # RMS of r over the samples outside the slips' motions, rad
    split_t: tuple[float, ...]   # the best place of each slip inside its motion, s
    eps: np.ndarray          # (E,) the relative heading of each epoch, rad (0 for the first)


def _bounds(cuts: Sequence[int], n_pos: int) -> list[tuple[int, int]]:
    """Per stretch, the positions [p0, p1) it holds for slips after the stills ``cuts`` (sorted; position
    2k: still k, 2g + 1: the motion after still g; a slip's own motion belongs to no stretch)."""
    edges = [2 * c + 1 for c in cuts]
    return list(zip([0] + [e + 1 for e in edges], edges + [n_pos]))


def _residual(S: _Samples, mounts: dict[str, np.ndarray], c: float, a: int, b: int, s: int) -> np.ndarray:
    """(b−a,) off-hinge angle about the model (rad) of samples a:b with the mounts of stretch s."""
    z = _columns(S, mounts, a, b, s)[0][:, 0]
    return np.arcsin(np.clip(z, -1.0, 1.0)) - np.arcsin(np.clip(c, -1.0, 1.0))


def _runs(pos: np.ndarray, cuts: Sequence[int]) -> list[tuple[int, int, int]]:
    """(a, b, stretch) of the samples a:b of each stretch (time order: contiguous), slips' motions left out."""
    n_pos = int(pos[-1]) + 1
    out = []
    for st, (p0, p1) in enumerate(_bounds(cuts, n_pos)):
        a, b = np.searchsorted(pos, [p0, p1], side="left")
        if b > a:
            out.append((int(a), int(b), st))
    return out


def _gap_rows(pos: np.ndarray, g: int) -> tuple[int, int]:
    """a:b, the samples of the motion after still g."""
    return int(np.searchsorted(pos, 2 * g + 1, side="left")), int(np.searchsorted(pos, 2 * g + 1, side="right"))


def _fit(S: _Samples, A0: dict[str, np.ndarray], cuts: Sequence[int], free: Sequence[np.ndarray],
         settings: MountSettings, init: tuple[np.ndarray, np.ndarray] | None = None, passes: int | None = None
         ) -> _Fit:
    """Least squares of the 2-DOF elbow constraint ``X_um · Z_fm = c`` (c: the arm's constant) over every
    sample. Stretch 0 (before the first slip) has the trial's mounts corrected by θ0 (the four observable
    components, held near 0 by the ridge); the slip after still ``cuts[i]`` adds a step Δi in the components
    ``free[i]`` ((4,) bool), so stretch s has θ0 + Σ_{i<s} Δi. Every heading epoch after the first (after a
    motion with clipped samples: the still attitudes' relative heading is lost there) has a free relative
    heading ε. The motion that holds a slip is left out of the fit and split afterwards at the place that fits
    best (before the place with the mounts before). init: (θ (S, 4) per stretch, ε (E,)) to start from;
    passes: Gauss–Newton passes (default ``settings.iterations``; one from a close start ranks places)."""
    cuts = tuple(cuts)
    n_st = len(cuts) + 1
    n_ep = int(S.epoch.max()) + 1 if S.epoch.size else 1
    runs = _runs(S.pos, cuts)
    blocks = [np.arange(4)] + [np.flatnonzero(f) for f in free]      # θ0, Δ1, Δ2, …
    first = np.cumsum([1] + [len(b) for b in blocks])                 # c, then the blocks, then ε1…
    n_par = int(first[-1]) + n_ep - 1
    steps = np.zeros((n_st, 4))
    eps = np.zeros(n_ep)
    if init is not None:
        theta0, eps = init[0], np.array(init[1], dtype=float)
        steps[0] = theta0[0]
        for i in range(1, n_st):
            steps[i, blocks[i]] = (theta0[i] - theta0[i - 1])[blocks[i]]
    lam = settings.ridge * float(sum(S.w_s[a:b].sum() for a, b, _ in runs))
    ridge = np.zeros(n_par)
    ridge[:5] = lam                        # c too: a real arm's off-hinge angle is a few degrees
    ridge[5:first[-1]] = _STEP_RIDGE * lam  # a whisper on the steps: a stretch of one still stays solvable
    ridge[first[-1]:] = _STEP_RIDGE * lam
    c = 0.0
    for _ in range(passes or settings.iterations):
        mounts = _mounts(np.cumsum(steps, axis=0), A0, eps if n_ep > 1 else None)
        N, rhs = np.diag(ridge), np.zeros(n_par)
        for a, b, st in runs:
            z_fm, x_um, d_eps = _columns(S, mounts, a, b, st)
            J4 = _jacobian(z_fm, x_um)
            A = np.zeros((b - a, n_par))
            A[:, 0] = -1.0
            for i, blk in enumerate(blocks[:st + 1]):                  # block i acts on stretches ≥ i
                A[:, first[i]:first[i + 1]] = J4[:, blk]
            if d_eps is not None:
                ep = S.epoch[a:b]
                for e in np.unique(ep[ep > 0]):
                    A[ep == e, first[-1] + e - 1] = d_eps[ep == e]
            Aw = A * S.w_s[a:b, None]
            N += A.T @ Aw
            rhs -= Aw.T @ z_fm[:, 0]
        current = np.concatenate([[0.0]] + [steps[i, b] for i, b in enumerate(blocks)] + [eps[1:]])
        x = np.linalg.solve(N, rhs - ridge * current)
        c = float(x[0])
        for i, b in enumerate(blocks):
            steps[i, b] += x[first[i]:first[i + 1]]
        eps[1:] += x[first[-1]:]
        if np.max(np.abs(x[1:])) < 1e-6:
            break
    theta = np.cumsum(steps, axis=0)
    mounts = _mounts(theta, A0, eps if n_ep > 1 else None)
    total = sum(float(np.sum(S.w_s[a:b] * _residual(S, mounts, c, a, b, st) ** 2)) for a, b, st in runs)
    noise = float(np.sqrt(total / max(sum(float(S.w_s[a:b].sum()) for a, b, _ in runs), 1e-12)))
    split_t = []
    for i, cut in enumerate(cuts):                                   # each slip's motion: before | after
        a, b = _gap_rows(S.pos, cut)
        if b == a:
            split_t.append(float("nan"))
            continue
        wr = S.w_s[a:b]
        before = wr * _residual(S, mounts, c, a, b, i) ** 2
        after = wr * _residual(S, mounts, c, a, b, i + 1) ** 2
        cost = np.concatenate([[0.0], np.cumsum(before)]) + np.concatenate([np.cumsum(after[::-1])[::-1], [0.0]])
        j = int(np.argmin(cost))
        total += float(cost[j])
        split_t.append(float(S.t_s[a + min(j, b - a - 1)]))
    return _Fit(cuts, theta, c, total, noise, tuple(split_t), eps)


# ---------------------------------------------------------------------------------------------- the search
def _with_cut(S: _Samples, A0: dict[str, np.ndarray], cuts: Sequence[int], free: dict[int, np.ndarray],
              settings: MountSettings, start: _Fit | None = None, passes: int | None = None) -> _Fit:
    """The fit with slips after ``cuts``, each free in ``free.get(cut, all four)`` components; started from
    the stretches of ``start`` (another fit) when given."""
    cuts = tuple(sorted(cuts))
    init = None
    if start is not None:   # each new stretch starts where the old fit had its first still
        first_still = np.array([0] + [c + 1 for c in cuts])
        init = (start.theta[np.searchsorted(np.asarray(start.cuts, dtype=int), first_still, side="left")],
                start.eps)
    return _fit(S, A0, cuts, [free.get(c, _OF[None]) for c in cuts], settings, init, passes)


def _stretch_weight(S: _Samples, cuts: Sequence[int], s: int, motion_only: bool = False) -> float:
    """Seconds of samples in stretch s (of the motions only: ``motion_only``)."""
    p0, p1 = _bounds(cuts, S.w_pos.shape[0])[s]
    w = S.w_pos[p0:p1]
    return float(w[(p0 + 1) % 2::2].sum() if motion_only else w.sum())


def _explained(S: _Samples, without: _Fit, with_: _Fit, k: int) -> float:
    """RMS (rad) of the misfit that the slip after still k removes, over the stretch after it in ``with_``."""
    gain = max(without.total - with_.total, 0.0)
    w = _stretch_weight(S, with_.cuts, with_.cuts.index(k) + 1)
    return float(np.sqrt(gain / w)) if w > 0 else 0.0


@dataclass(frozen=True)
class _Found:
    """A slip the search kept (see MountSlip); explained in rad."""

    cut: int
    imu: str | None
    misfit_ratio: dict[str, float]
    explained: float
    possible: tuple[int, int] = (-1, -1)


def _attribute(S: _Samples, A0: dict[str, np.ndarray], fit: _Fit, cut: int, settings: MountSettings
               ) -> tuple[str | None, dict[str, float], _Fit]:
    """Which sensor slipped at ``cut`` of ``fit`` (all components free at every slip): a step of one sensor
    alone that fits about as well as a step of both (misfit ratio ≤ attribution_ratio) when the other's alone
    does not. Returns the sensor (None: cannot tell, or both), the ratios and the fit with that step."""
    alone = {name: _with_cut(S, A0, fit.cuts, {cut: _OF[name]}, settings, fit) for name in IMUS}
    ratio = {name: f.total / max(fit.total, 1e-300) for name, f in alone.items()}
    plausible = [name for name in IMUS if ratio[name] <= settings.attribution_ratio]
    imu = plausible[0] if len(plausible) == 1 else None
    return imu, ratio, alone[imu] if imu is not None else fit


def _search(S: _Samples, A0: dict[str, np.ndarray], n_stills: int, settings: MountSettings
            ) -> tuple[_Fit, tuple[_Found, ...]]:
    """Forward selection of up to ``max_slips`` places (each the one that fits best), then backward
    elimination: drop the weakest slip while one is too small or not significant (see MountSettings), judged
    in the model that holds all the others — one unmodelled slip must not hide another. Every stretch after a
    slip must hold ``min_motion_s`` of motion (stills alone cannot fix four components). Returns the fit (each
    slip's step on its sensor) and the slips kept."""

    def valid(cuts: tuple[int, ...]) -> bool:
        return all(_stretch_weight(S, cuts, s, motion_only=True) >= settings.min_motion_s
                   for s in range(1, len(cuts) + 1))

    def places(cuts: tuple[int, ...]) -> list[int]:
        return [k for k in range(n_stills - 1) if k not in cuts and valid(tuple(sorted(cuts + (k,))))]

    fit = base = _with_cut(S, A0, (), {}, settings)
    first: dict[int, float] = {}     # the first round's misfit per place (where else the first slip fits)
    for _ in range(settings.max_slips):
        # candidates ranked after one Gauss–Newton pass from the current fit (the model is nearly linear)
        # (the first round from the trial's alignment: a fit without the slip can be far off with one)
        start = fit if fit.cuts else None
        trials = {k: _with_cut(S, A0, fit.cuts + (k,), {}, settings, start, passes=1) for k in places(fit.cuts)}
        if not trials:
            break
        k = min(trials, key=lambda c: trials[c].total)
        best = _with_cut(S, A0, fit.cuts + (k,), {}, settings, trials[k])
        if best.total > 0.5 * fit.total:   # a place that does not halve the misfit is noise
            break
        if not first:
            first = {c: f.total for c, f in trials.items()}
        fit = best
    while True:
        verdicts = []
        for cut in fit.cuts:
            imu, ratio, stepped = _attribute(S, A0, fit, cut, settings)
            i = fit.cuts.index(cut)
            size = np.degrees(float(np.linalg.norm(stepped.theta[i + 1] - stepped.theta[i])))
            without = _with_cut(S, A0, tuple(c for c in fit.cuts if c != cut), {}, settings, fit)
            explained = _explained(S, without, stepped, cut)
            score = min(size / settings.min_slip_deg, explained / max(settings.noise_factor * stepped.noise, 1e-300))
            verdicts.append((score, _Found(cut, imu, ratio, explained), without))
        if not verdicts:
            break
        score, weakest, without = min(verdicts, key=lambda v: v[0])
        if score >= 1.0:
            break
        fit = without
    found = [v[1] for v in verdicts]
    free = {f.cut: _OF[f.imu] for f in found}
    if found:
        fit = _with_cut(S, A0, fit.cuts, free, settings, fit)
    out = []
    for f in found:   # where else each slip fits about as well, the others in place
        others = tuple(c for c in fit.cuts if c != f.cut)
        if not others:   # one slip: the first round ranked every place already
            alt, without = first, base.total
        else:
            alt = {k: _with_cut(S, A0, others + (k,), {**free, k: free[f.cut]}, settings, fit, passes=1).total
                   for k in places(others)}
            without = _with_cut(S, A0, others, free, settings, fit).total
        near = [k for k, tot in alt.items() if tot - fit.total <= settings.ambiguity_share * (without - fit.total)]
        near = near or [f.cut]
        out.append(_Found(f.cut, f.imu, f.misfit_ratio, f.explained, (min(near + [f.cut]), max(near + [f.cut]))))
    return fit, tuple(out)


# ------------------------------------------------------------------------------- the elbow's position (B)
#: the axis each sensor's slip about cannot be seen by the elbow's angles, and the two axes spanning the plane
#: the elbow's position turns in about it: the upper arm's X (flexion), the forearm's Z (pronation)
UNSEEN = {"upper_arm": (0, 1, 2), "forearm": (2, 0, 1)}


@dataclass(frozen=True)
class _Unseen:
    """A step of the elbow's position about a sensor's unseen axis between motions g_before and g_after."""

    imu: str
    g_before: int
    g_after: int
    angle: float             # the slip about the unseen axis, rad (the position turned by −angle)


def _elbow_angles(S: _Samples, R_seg_imu: dict[str, np.ndarray], settings: MountSettings
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(W−1, 2) each: the elbow's position angle about each sensor's unseen axis per motion, in its segment
    frame with the mount in force at the motion's start (rad; NaN where not estimated or not usable), its
    standard error (rad) and its distance from that axis (the lever, m)."""
    n = S.elbow.shape[0]
    phi, se, levers = np.full((n, 2), np.nan), np.full((n, 2), np.nan), np.full((n, 2), np.nan)
    for j, name in enumerate(IMUS):
        a, b, c = UNSEEN[name]
        for g in range(n):
            if not np.all(np.isfinite(S.elbow[g, j])):
                continue
            A = R_seg_imu[name][g]
            o, C = A @ S.elbow[g, j], A @ S.elbow_cov[g, j] @ A.T
            lever = float(np.hypot(o[b], o[c]))
            if lever < settings.elbow_min_lever_m:
                continue
            e = float(np.sqrt(0.5 * (C[b, b] + C[c, c])) / lever)
            if e <= np.radians(settings.elbow_max_se_deg):
                phi[g, j], se[g, j], levers[g, j] = np.arctan2(o[c], o[b]), e, lever
    return phi, se, levers


def _unseen_steps(phi: np.ndarray, se: np.ndarray, levers: np.ndarray, motion_epoch: np.ndarray,
                  settings: MountSettings) -> list[_Unseen]:
    """Steps of each sensor's elbow-position angle between motions (binary segmentation, at most max_slips):
    kept when ≥ max(min_slip_deg, elbow_min_shift_m / lever) and ≥ noise_factor × the step's standard error
    (from the scatter about the piecewise means, at least the estimates' own). Motions of different heading
    epochs (``motion_epoch``) are not compared: a lost relative heading turns the elbow's estimated position."""
    out = []
    for j, name in enumerate(IMUS):
        g = np.flatnonzero(np.isfinite(phi[:, j]))
        if g.size < 2:
            continue
        x = np.unwrap(phi[g, j])
        floor = max(np.radians(settings.min_slip_deg), settings.elbow_min_shift_m / float(np.median(levers[g, j])))
        forced = [i for i in range(1, g.size) if motion_epoch[g[i]] != motion_epoch[g[i - 1]]]
        cuts: list[int] = list(forced)                         # indices into g: a step before x[i]
        for _ in range(settings.max_slips):
            best = None
            for i in range(1, g.size):
                if i in cuts:
                    continue
                bounds = [0] + sorted(cuts + [i]) + [g.size]
                means = [x[p:q].mean() for p, q in zip(bounds[:-1], bounds[1:])]
                resid = np.concatenate([x[p:q] - m for (p, q), m in zip(zip(bounds[:-1], bounds[1:]), means)])
                dof = max(g.size - len(means), 1)
                sd = max(float(np.sqrt(np.sum(resid**2) / dof)), float(np.sqrt(np.mean(se[g, j] ** 2))))
                k = sorted(cuts + [i]).index(i)
                n_b, n_a = bounds[k + 1] - bounds[k], bounds[k + 2] - bounds[k + 1]
                step = means[k + 1] - means[k]
                z = abs(step) / (sd * np.sqrt(1.0 / n_b + 1.0 / n_a))
                if best is None or z > best[0]:
                    best = (z, i, step)
            if best is None:
                break
            z, i, step = best
            if abs(step) < floor or z < settings.noise_factor:
                break
            cuts.append(i)
        for i in sorted(set(cuts) - set(forced)):
            bounds = [0] + sorted(cuts) + [g.size]
            k = bounds.index(i)
            out.append(_Unseen(name, int(g[i - 1]), int(g[i]),
                               -float(x[bounds[k]:bounds[k + 1]].mean() - x[bounds[k - 1]:bounds[k]].mean())))
    return out


def _still_angles(R_um_fm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(W,) flexion, off-hinge angle and pronation (rad) of R_um_fm = Rx(flexion) Ry(off-hinge) Rz(pronation)."""
    return (np.arctan2(-R_um_fm[:, 1, 2], R_um_fm[:, 2, 2]), np.arcsin(np.clip(R_um_fm[:, 0, 2], -1.0, 1.0)),
            np.arctan2(-R_um_fm[:, 0, 1], R_um_fm[:, 0, 0]))


def mount_check(t_s: np.ndarray, stills: Sequence[Window], still_t_s: np.ndarray, upper_arm: ImuAtStills,
                forearm: ImuAtStills, settings: MountSettings = MountSettings(),
                gyro_clipped: np.ndarray | None = None, acc_clipped: np.ndarray | None = None,
                increments: dict[tuple[int, int], np.ndarray] | None = None) -> MountCheck:
    """Detect strap slips from the elbow's angles (A) and position (B) and re-align after each (module docstring).

    t_s: (N,) s, the recording's clock; stills: the W still windows from the alignment posture on (the
    pipeline's ``layout.stills[layout.stills.index(layout.neutral):]``); still_t_s: (W,) s, the mean time of
    each still's averaged interior (the times of the bias means); upper_arm, forearm: see ImuAtStills.
    gyro_clipped, acc_clipped: (N,) bool or None, True where either sensor's gyroscope (accelerometer) is at
    its range (recovered gyro runs included): a motion's relative attitude is not used from its first clipped
    gyro sample on, the stills after it get a free relative heading (a new epoch), and a throw with either
    kind gives no elbow position.
    increments: optionally, per motion (its sample range (i0, i1) from the end of one still to the start of the
    next, inclusive), both gyros' Magnus increments (4, i1 − i0 − 1, 2) as the pipeline's heading chain made
    them with the same bias model: reused instead of computed again.
    Right-arm data (a left arm mirrored first, as the pipeline does). Inputs are not modified. ValueError
    when the shapes do not agree."""
    W = len(stills)
    for name, imu in (("upper_arm", upper_arm), ("forearm", forearm)):
        if imu.R_g_imu.shape != (W, 3, 3) or imu.bias_rps.shape != (W, 3) or \
                imu.gyr_rps.shape != (len(t_s), 3) or imu.acc_mps2.shape != (len(t_s), 3):
            raise ValueError(f"{name}: R_g_imu {imu.R_g_imu.shape}, bias_rps {imu.bias_rps.shape}, gyr_rps "
                             f"{imu.gyr_rps.shape} and acc_mps2 {imu.acc_mps2.shape} do not match {W} still "
                             f"windows and {len(t_s)} samples")
    for name, mask in (("gyro_clipped", gyro_clipped), ("acc_clipped", acc_clipped)):
        if mask is not None and np.shape(mask) != (len(t_s),):
            raise ValueError(f"{name} has shape {np.shape(mask)}, not ({len(t_s)},)")
    if np.shape(still_t_s) != (W,):
        raise ValueError(f"still_t_s has shape {np.shape(still_t_s)}, not ({W},)")
    A0 = {"upper_arm": np.asarray(upper_arm.R_seg_imu, dtype=float),
          "forearm": np.asarray(forearm.R_seg_imu, dtype=float)}
    R_um_fm = A0["upper_arm"] @ np.swapaxes(upper_arm.R_g_imu, 1, 2) @ forearm.R_g_imu @ A0["forearm"].T
    flex, off, pron = _still_angles(R_um_fm)
    S = _samples(np.asarray(t_s, dtype=float), stills, np.asarray(still_t_s, dtype=float), upper_arm, forearm,
                 settings.fit_rate_hz, gyro_clipped, acc_clipped, settings.elbow_min_rate_dps,
                 settings.elbow_window_s, increments)
    fit, found = _search(S, A0, W, settings) if W >= 3 else (_with_cut(S, A0, (), {}, settings), ())
    noise = fit.noise
    # the mounts in force from each still on, from the elbow's angles
    stretch = np.searchsorted(np.asarray(fit.cuts, dtype=int), np.arange(W), side="left")
    mounts = _mounts(fit.theta - fit.theta[0], A0)
    R_seg_imu = {name: mounts[name][stretch] for name in IMUS}
    misfit = np.full(max(W - 1, 0), np.nan)
    fitted = _mounts(fit.theta, A0, fit.eps if fit.eps.size > 1 else None)
    for g in range(W - 1):
        a, b = _gap_rows(S.pos, g)
        if b > a:
            r = _residual(S, fitted, fit.c, a, b, int(stretch[g]))
            misfit[g] = np.degrees(np.sqrt(np.sum(S.w_s[a:b] * r**2) / np.sum(S.w_s[a:b])))
    misfit_thr = max(settings.min_misfit_deg, settings.noise_factor * float(np.degrees(noise)))
    slips = []
    for i, f in enumerate(found):
        d = fit.theta[i + 1] - fit.theta[i]
        slips.append(dict(after_still=f.cut, time_s=fit.split_t[i], possible_after_stills=f.possible, imu=f.imu,
                          rotvec_seg_deg={name: np.degrees(v) for name, v in _rotvecs(d).items()},
                          step_rms_deg=float(np.degrees(f.explained)), misfit_ratio=f.misfit_ratio))
    # the elbow's position: the turns about the axes the angles cannot see
    phi, phi_se, levers = _elbow_angles(S, R_seg_imu, settings)
    if settings.use_elbow_position:
        for u in _unseen_steps(phi, phi_se, levers, S.motion_epoch, settings):
            axis = UNSEEN[u.imu][0]
            # a slip the angles found between the two motions: this sensor's takes the turn; another's, or one
            # of either sensor, makes it ambiguous (its split between the sensors moves the elbow's position)
            near = [sl for sl in slips if u.g_before <= sl["after_still"] <= u.g_after]
            if any(sl["imu"] != u.imu for sl in near):
                continue
            if near:
                sl = near[0]
            else:
                # after the motion that still fits the old mount, before the one that fits the new
                sl = dict(after_still=u.g_before, time_s=float("nan"),
                          possible_after_stills=(u.g_before, u.g_after - 1), imu=u.imu,
                          rotvec_seg_deg={name: np.zeros(3) for name in IMUS}, step_rms_deg=0.0,
                          misfit_ratio={name: float("nan") for name in IMUS})
                slips.append(sl)
            sl["rotvec_seg_deg"][u.imu][axis] = np.degrees(u.angle)
            turn = Rotation.from_rotvec(u.angle * np.eye(3)[axis]).as_matrix()
            later = np.arange(W) > sl["after_still"]
            R_seg_imu[u.imu] = np.where(later[:, None, None], turn @ R_seg_imu[u.imu], R_seg_imu[u.imu])
    slips.sort(key=lambda sl: sl["after_still"])
    out = []
    for sl in slips:
        first, last = sl.pop("possible_after_stills")
        out.append(MountSlip(
            between_s=(float(t_s[stills[first].i1 - 1]), float(t_s[stills[last + 1].i0])),
            possible_after_stills=(first, last),
            angle_deg=float(np.linalg.norm(np.concatenate(list(sl["rotvec_seg_deg"].values())))), **sl))
    return MountCheck(
        still_off_hinge_deg=np.degrees(off), still_flexion_deg=np.degrees(flex), still_pronation_deg=np.degrees(pron),
        motion_misfit_deg=misfit, motion_suspect=np.nan_to_num(misfit, nan=0.0) > misfit_thr,
        misfit_threshold_deg=misfit_thr, noise_deg=float(np.degrees(noise)),
        step_threshold_deg=float(settings.noise_factor * np.degrees(noise)), min_slip_deg=settings.min_slip_deg,
        slips=tuple(out), R_seg_imu=R_seg_imu, motion_elbow_angle_deg=np.degrees(phi),
        elbow_imu_m=S.elbow, elbow_cov_m2=S.elbow_cov, elbow_clipped_imu_m=S.elbow_clipped,
        elbow_clipped_cov_m2=S.elbow_clipped_cov)
