"""The one entry point into the analysis core: ``analyze_session``.

recording → (mirror a left arm) → still windows and session layout → gyro biases → alignment → magnetic
reference → per throw: initial attitude → strapdown → frames graph → rotation rates → chain timing →
trajectory → quality. Every stage is a module of its own; this one only wires them.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from .accel_bias import AccelBias, AccelBiasSettings, estimate_accel_bias
from .alignment import Alignment, align_imu
from .anthropometry import Athlete
from .attitude import _increment_quats, final_from_increments, strapdown, triad
from .chain_timing import positive_lobe
from .dynamics import ArmMotion, Ball, JointLoads, default_ball_position, joint_loads, load_series
from .errors import AnalysisError
from .filters import SwitchableFilterSettings, switchable_lowpass
from .frames import FrameGraph
from .handedness import mirror_arm, mirror_athlete, mirror_points, mirror_rotation
from .clipping import ClipSettings, GyroRecovery, clipped_axes, recover_gyro
from .mount import ImuAtStills, MountCheck, MountSettings, mount_check
from .quality import ElbowResidual, QualitySettings, elbow_acceleration_residual, find_gaps, runs_s
from .recording import STANDARD_GRAVITY_MPS2, ArmRecording, ImuRecording
from .results import TIMING_KEYS, Peak, SessionResult, ThrowQuality, ThrowResult
from .rotations import rotation_rates
from .segmentation import SegmentationSettings, SessionLayout, Window, session_layout
from .sensor_position import SensorPosition, SensorPositionSettings, sensor_positions
from .trajectory import ArmPath, arm_path, free_acceleration

Progress = Callable[[str, float], None]
UP = np.array([0.0, 0.0, 1.0])
IMUS = ("upper_arm", "forearm")
SEGMENT_FRAME = {"upper_arm": "um", "forearm": "fm"}
IMU_FRAME = {"upper_arm": "imu_um", "forearm": "imu_fm"}


@dataclass(frozen=True)
class AnalysisSettings:
    """Documented defaults of the whole analysis.

    still_trim_s: seconds cut from each end of a still window before averaging (detection edges blur);
    elbow_weight: w of eq. 38; upper_arm_k_factor: apply the seed's eq. 43 scale (off: rigid body);
    use_magnetometer: take the heading from the magnetometer when it is consistent with the alignment
    reading (dip within mag_dip_tolerance_deg, field strength within mag_norm_tolerance) and with the
    gyroscope-propagated heading (within mag_heading_tolerance_deg); otherwise the heading is propagated by
    the gyroscope from the alignment posture (see ``_initial_attitude``).
    accel_bias: each accelerometer's bias from the session's stills (|a − b| = g: accel_bias.py), subtracted
    before the alignment when the stills agree.
    sensor_position: where each IMU sits on its segment — declared, estimated from the throws (the elbow both
    sensors share: sensor_position.py; it needs the mount check's pass) or the default.
    ball_mass_kg: 0 = no ball; release is taken at the peak of upper-arm internal rotation (ball release
    coincides with it within a few ms in pitching: Fleisig et al. 1995).
    """

    segmentation: SegmentationSettings = field(default_factory=SegmentationSettings)
    still_trim_s: float = 0.1
    elbow_weight: float = 0.5
    upper_arm_k_factor: bool = False
    use_magnetometer: bool = True
    mag_dip_tolerance_deg: float = 5.0
    mag_norm_tolerance: float = 0.15
    mag_heading_tolerance_deg: float = 3.0
    min_sample_rate_hz: float = 50.0
    alignment_direction_max_ratio: float = 0.8   # backward / forward excursion above which "forward" is a guess
    filter: SwitchableFilterSettings = field(default_factory=SwitchableFilterSettings)
    quality: QualitySettings = field(default_factory=QualitySettings)
    clipping: ClipSettings = field(default_factory=ClipSettings)
    mount: MountSettings = field(default_factory=MountSettings)
    check_mount: bool = True         # strap slip: detect a sensor turning on its segment and re-align (mount.py)
    max_slip_in_throw_deg: float = 4.0   # a slip inside a throw's motion larger than this makes the throw bad
    sensor_position: SensorPositionSettings = field(default_factory=SensorPositionSettings)
    accel_bias: AccelBiasSettings = field(default_factory=AccelBiasSettings)
    recover_clipped: bool = True     # reconstruct clipped gyroscope runs where the physics allows (clipping.py)
    ball_mass_kg: float = 0.0        # a ball at the hand until release (the peak of internal rotation)
    seed_simplified_dynamics: bool = False  # the seed's eqs 66/68 instead of full Newton–Euler


def _interior(w: Window, trim: int) -> slice:
    t = min(trim, w.n // 4)
    return slice(w.i0 + t, w.i1 - t)


def still_mean(x: np.ndarray, w: Window, trim: int) -> np.ndarray:
    """(…,) mean of (N, …) ``x`` over still window ``w`` without ``trim`` samples at each end (at most a
    quarter of the window): the detection's edges blur."""
    return x[_interior(w, trim)].mean(axis=0)


@dataclass(frozen=True)
class _StillMeans:
    """:func:`still_mean` of one IMU's series over each of a session's still windows, computed once per
    session (one ``np.add.reduceat`` per series) instead of once per window, throw and use.

    ``row[w]``: the row of window ``w``; ``t_s`` (W,) s, ``gyr_rps`` (W, 3) rad/s, ``acc_mps2`` (W, 3) m/s²,
    ``mag_ut`` (W, 3) µT or None. A window not in the table is averaged on the spot (see :meth:`of`)."""

    imu: ImuRecording
    trim: int
    row: dict[Window, int]
    t_s: np.ndarray
    gyr_rps: np.ndarray
    acc_mps2: np.ndarray
    mag_ut: np.ndarray | None

    def of(self, series: str, w: Window) -> np.ndarray:
        """The mean of ``series`` (an ImuRecording field name) over ``w``'s interior: (3,) or () for t_s."""
        k = self.row.get(w)
        if k is None:
            return still_mean(getattr(self.imu, series), w, self.trim)
        return getattr(self, series)[k]


def _still_means(imu: ImuRecording, windows: tuple[Window, ...], trim: int) -> _StillMeans:
    """The :class:`_StillMeans` of ``imu`` over ``windows`` (ordered, disjoint: a layout's stills)."""
    interiors = [_interior(w, trim) for w in windows]
    bounds = np.array([[s.start, s.stop] for s in interiors], dtype=np.intp).reshape(-1)
    if bounds.size == 0 or np.any(np.diff(bounds) <= 0):  # not ordered and disjoint: one window at a time
        return _StillMeans(imu, trim, {}, *(None,) * 4)
    counts = np.diff(bounds)[::2]

    def mean(x: np.ndarray) -> np.ndarray:
        # reduceat sums [b0:b1], [b1:b2], …: every other one is a window's interior (the rest lie between them)
        sums = np.add.reduceat(x[:bounds[-1]], bounds[:-1], axis=0)[::2]
        return sums / counts.reshape((-1,) + (1,) * (x.ndim - 1))

    return _StillMeans(imu, trim, {w: k for k, w in enumerate(windows)}, mean(imu.t_s), mean(imu.gyr_rps),
                       mean(imu.acc_mps2), None if imu.mag_ut is None else mean(imu.mag_ut))


def _bias_series(means: _StillMeans, a: Window, b: Window, i0: int, i1: int) -> np.ndarray:
    """(i1−i0, 3) gyro bias, linear in time between the means of still windows a and b."""
    ba, bb = means.of("gyr_rps", a), means.of("gyr_rps", b)
    ta, tb = means.of("t_s", a), means.of("t_s", b)
    frac = np.clip((means.imu.t_s[i0:i1] - ta) / max(tb - ta, 1e-9), 0.0, 1.0)[:, None]
    return ba + frac * (bb - ba)


def _horizontal_pair(R_g_imu: np.ndarray, up_imu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A global horizontal axis and its IMU coordinates, the one least aligned with up (for TRIAD)."""
    cands = [(R_g_imu.T @ h, h) for h in (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))]
    return min(cands, key=lambda c: abs(float(c[0] @ up_imu) / np.linalg.norm(up_imu)))


def gyro_attitudes_at_stills(imu: ImuRecording, stills: tuple[Window, ...], R_first: np.ndarray,
                             trim: int) -> list[np.ndarray]:
    """R_g_imu (3, 3) in each still window, propagated by the gyroscope from ``R_first`` in ``stills[0]``
    and re-levelled by the accelerometer in every still (heading kept, tilt from gravity)."""
    return _gyro_attitudes_at_stills((_still_means(imu, stills, trim),), stills, (R_first,))[0]


def _gyro_attitudes_at_stills(means: tuple[_StillMeans, ...], stills: tuple[Window, ...],
                              R_first: tuple[np.ndarray, ...],
                              increments: dict[tuple[int, int], np.ndarray] | None = None) -> list[list[np.ndarray]]:
    """:func:`gyro_attitudes_at_stills` for several IMUs on one clock (each with its session still means and
    (3, 3) start attitude) at once: one strapdown call per gap between stills for all of them, each IMU
    exactly as on its own. Returns one list of (3, 3) per IMU; ``increments`` (a dict), when given, receives
    each gap's Magnus increments (4, n − 1, k) under its sample range (i0, i1), for the mount check."""
    t_s = means[0].imu.t_s
    out = [[R] for R in R_first]
    for a, b in zip(stills[:-1], stills[1:]):
        i0, i1 = a.i1 - 1, b.i0 + 1
        gyr = np.stack([m.imu.gyr_rps[i0:i1] - _bias_series(m, a, b, i0, i1) for m in means], axis=1)
        R0 = np.stack([o[-1] for o in out])
        if i1 - i0 < 2:
            R_pred = R0.copy()
        else:
            q = _increment_quats(t_s[i0:i1], gyr)
            if increments is not None:
                increments[(i0, i1)] = q
            R_pred = final_from_increments(q, R0)                                       # (k, 3, 3)
        for m, o, R in zip(means, out, R_pred):
            up = m.of("acc_mps2", b)
            h_imu, h_g = _horizontal_pair(R, up)
            o.append(triad(up, h_imu, UP, h_g))
    return out


def _with_gyro_headings(ctx: dict[str, "_ImuContext"], stills: tuple[Window, ...],
                        R_first: dict[str, np.ndarray | None]) -> dict[str, "_ImuContext"]:
    """The contexts with their gyroscope-propagated attitudes at the stills: computed only when a throw
    needs them (no usable magnetometer), then for every IMU that has a start attitude ``R_first`` in
    ``stills[0]`` in one pass (both IMUs share the clock); the others get none."""
    names = tuple(n for n in ctx if R_first[n] is not None)
    increments: dict[tuple[int, int], np.ndarray] = {}

    @functools.cache
    def headings() -> dict[str, dict[int, np.ndarray]]:
        Rs = _gyro_attitudes_at_stills(tuple(ctx[n].means for n in names), stills, tuple(R_first[n] for n in names),
                                       increments if names == IMUS else None)
        return {n: {w.i0: R for w, R in zip(stills, R_n)} for n, R_n in zip(names, Rs)}

    def of(name: str) -> Callable[[], dict[int, np.ndarray] | None]:
        return (lambda: headings()[name]) if name in names else (lambda: None)

    return {n: replace(c, gyro_R_at_still=of(n), gyro_increments=lambda: increments) for n, c in ctx.items()}


@dataclass(frozen=True)
class _ImuContext:
    """What the per-throw stage needs of one IMU (mirrored into right-arm data)."""

    imu: ImuRecording
    means: _StillMeans                    # still means over the layout's still windows
    alignment: Alignment
    mag_ref_g: np.ndarray | None
    gyro_R_at_still: Callable[[], dict[int, np.ndarray] | None] = lambda: None  # see _with_gyro_headings
    # both IMUs' Magnus increments per gap between stills (filled with gyro_R_at_still): for the mount check
    gyro_increments: Callable[[], dict[tuple[int, int], np.ndarray]] = lambda: {}


def heading_difference_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """The rotation about the vertical from attitude ``R_b`` to ``R_a`` (both R_g_imu (3, 3) with the same tilt),
    degrees in (−180, 180]."""
    D = R_a @ R_b.T
    return float(np.degrees(np.arctan2(D[1, 0] - D[0, 1], D[0, 0] + D[1, 1])))


@dataclass(frozen=True)
class _Heading:
    """The initial attitude of one IMU at a throw's set position and where its heading came from."""

    R_g_imu: np.ndarray
    source: str                     # "magnetometer" or "gyroscope"
    note: str | None = None         # why the magnetometer was not used (a fallback that costs no accuracy)
    warning: str | None = None      # the magnetometer was doubtful and used all the same


def _initial_attitude(ctx: _ImuContext, pre: Window, settings: AnalysisSettings) -> _Heading:
    """R_g_imu at the set position (still window ``pre``) and its heading source.

    The magnetometer gives the heading when three independent checks against the alignment posture pass
    (ERRATA §3.4.1; the field is a constant of the place, the sensor's frame carries it): the field's
    inclination (dip) within ``mag_dip_tolerance_deg``, its strength within ``mag_norm_tolerance``, and —
    when the gyroscope-propagated attitude in this still is known (a session with its own alignment trial,
    or a live stretch with its start attitude) — its heading within ``mag_heading_tolerance_deg`` of the
    gyroscope's. A disturbance that turns the field without changing its strength or dip (a steel structure
    nearby) fails the third; a sensor-carried offset (a phone in the sleeve) usually all three. Otherwise
    the heading is the gyroscope's (propagated through every still since the alignment posture, re-levelled
    by the accelerometer in each), which is as accurate over a session as the sensors' calibration."""
    up = ctx.means.of("acc_mps2", pre)
    propagated = ctx.gyro_R_at_still()
    if ctx.mag_ref_g is None:
        return _Heading(propagated[pre.i0], "gyroscope")
    m = ctx.means.of("mag_ut", pre)
    R_mag = triad(up, m, UP, ctx.mag_ref_g)
    # inclination: the field's angle below the horizontal (the magnetic dip), here and in the alignment
    dip = np.degrees(np.arcsin(np.clip(-(up @ m) / np.linalg.norm(up) / np.linalg.norm(m), -1, 1)))
    dip_ref = np.degrees(np.arcsin(np.clip(-ctx.mag_ref_g[2] / np.linalg.norm(ctx.mag_ref_g), -1, 1)))
    norm_ratio = np.linalg.norm(m) / np.linalg.norm(ctx.mag_ref_g)
    failed = []
    if abs(dip - dip_ref) > settings.mag_dip_tolerance_deg:
        failed.append(f"inclination {dip:.0f}° vs {dip_ref:.0f}° in the alignment posture")
    if abs(norm_ratio - 1.0) > settings.mag_norm_tolerance:
        failed.append(f"strength ×{norm_ratio:.2f} of the alignment posture's")
    if propagated is not None:
        d_psi = heading_difference_deg(R_mag, propagated[pre.i0])
        if abs(d_psi) > settings.mag_heading_tolerance_deg:
            failed.append(f"its heading {d_psi:+.0f}° off the gyroscope's")
    if not failed:
        return _Heading(R_mag, "magnetometer")
    why = f"magnetic field disturbed at the set position ({', '.join(failed)})"
    if propagated is None:  # a reused alignment: nothing to propagate from, the magnetometer is all there is
        return _Heading(R_mag, "magnetometer", warning=f"{why}: heading from it all the same (no alignment trial "
                                                       "in this session): paths, loads and timing may be off")
    return _Heading(propagated[pre.i0], "gyroscope", note=f"{why}: heading from the gyroscope instead")


@dataclass(frozen=True)
class _ThrowKinematics:
    """Attitudes and rates of one throw window (right-arm data)."""

    t: np.ndarray
    R_g_imu: dict[str, np.ndarray]
    gyr_imu: dict[str, np.ndarray]        # bias-corrected body rates, rad/s
    acc_free_g: dict[str, np.ndarray]     # IMU accelerations, gravity removed, m/s²
    g_mps2: float
    R_g_um: np.ndarray
    R_g_fm: np.ndarray
    omega_g: dict[str, np.ndarray]
    heading_source: str
    heading_sources: dict[str, str]      # per IMU
    warnings: tuple[str, ...]             # make the throw "warn"
    notes: tuple[str, ...]                # information only (a fallback that costs no accuracy)


def _throw_kinematics(ctx: dict[str, _ImuContext], pre: Window, post: Window, i0: int, i1: int,
                      settings: AnalysisSettings, R_seg_imu: dict[str, np.ndarray] | None = None) -> _ThrowKinematics:
    """Initial attitude → strapdown → the frames graph (seed Fig. 17) for one throw window."""
    t = ctx["upper_arm"].imu.t_s[i0:i1]
    gyr, R0, acc_free, g_here, warnings, notes, sources = {}, {}, {}, [], [], [], {}
    for name in IMUS:
        c = ctx[name]
        gyr[name] = c.imu.gyr_rps[i0:i1] - _bias_series(c.means, pre, post, i0, i1)
        h = _initial_attitude(c, pre, settings)
        R0[name], sources[name] = h.R_g_imu, h.source
        if h.warning:
            warnings.append(f"{name.replace('_', ' ')} sensor: {h.warning}")
        if h.note:
            notes.append(f"{name.replace('_', ' ')} sensor: {h.note}")
        g_here.append(float(np.linalg.norm(c.means.of("acc_mps2", pre))))
    # both IMUs in one call (one clock: one spline, one prefix scan), each exactly as on its own
    R_g_imus = strapdown(t, np.stack([gyr[n] for n in IMUS], axis=1), np.stack([R0[n] for n in IMUS]))
    graph = FrameGraph()
    for k, name in enumerate(IMUS):
        graph.add_transform("g", IMU_FRAME[name], R_g_imus[:, k])
        graph.add_transform(SEGMENT_FRAME[name], IMU_FRAME[name],
                            ctx[name].alignment.R_seg_imu if R_seg_imu is None else R_seg_imu[name])
    R_g_imu = {name: graph.rotation("g", IMU_FRAME[name]) for name in IMUS}
    for name, g in zip(IMUS, g_here):
        acc_free[name] = free_acceleration(R_g_imu[name], ctx[name].imu.acc_mps2[i0:i1], g)
    return _ThrowKinematics(
        t=t, R_g_imu=R_g_imu, gyr_imu=gyr, acc_free_g=acc_free, g_mps2=float(np.mean(g_here)),
        R_g_um=graph.rotation("g", "um"), R_g_fm=graph.rotation("g", "fm"),
        omega_g={name: np.einsum("nij,nj->ni", R_g_imu[name], gyr[name]) for name in IMUS},
        heading_source="magnetometer" if set(sources.values()) == {"magnetometer"} else "gyroscope",
        heading_sources=sources, warnings=tuple(warnings), notes=tuple(notes))


def _angular_accelerations(kin: _ThrowKinematics, fs: float, settings: AnalysisSettings) -> dict[str, np.ndarray]:
    """(N, 3) α of each IMU in the global frame: the body rates, switchable-filtered together (one stage mask:
    the arm's fast phase is one event), differentiated (seed ch. 6), then rotated:
    ``α_g = R_g_imu · d/dt ω_imu`` (the body-frame derivative; ω × ω = 0)."""
    both = np.concatenate([kin.gyr_imu[n] for n in IMUS], axis=1)
    d = np.gradient(switchable_lowpass(both, fs, settings.filter).filtered, kin.t, axis=0)
    return {n: np.einsum("nij,nj->ni", kin.R_g_imu[n], d[:, 3 * k:3 * k + 3]) for k, n in enumerate(IMUS)}


def _throw_loads(kin: _ThrowKinematics, athlete: Athlete, release_s: float | None, fs: float,
                 settings: AnalysisSettings) -> tuple[JointLoads, ArmMotion]:
    alpha = _angular_accelerations(kin, fs, settings)
    motion = ArmMotion(kin.R_g_um, kin.R_g_fm, kin.omega_g["upper_arm"], kin.omega_g["forearm"],
                       alpha["upper_arm"], alpha["forearm"], kin.acc_free_g["upper_arm"], kin.acc_free_g["forearm"])
    ball = None
    if settings.ball_mass_kg > 0:
        held = kin.t <= (release_s if release_s is not None else kin.t[-1])
        ball = Ball(settings.ball_mass_kg, default_ball_position(athlete.forearm), held)
    return joint_loads(motion, athlete.upper_arm, athlete.forearm, ball,
                       seed_simplified=settings.seed_simplified_dynamics, g_mps2=kin.g_mps2), motion


def _throw_quality(t: np.ndarray, fs: float, timing: dict, clipped: dict[str, np.ndarray],
                   recovery: dict[str, GyroRecovery], mismatch: np.ndarray, kin: _ThrowKinematics, q: QualitySettings,
                   residual: ElbowResidual) -> ThrowQuality:
    """Dropped samples, clipping, the heading, the timing lobes, the elbow constraint → ok / warn / bad with
    reasons (module quality; docs/quality.md). Each reason names the cause and what it affects."""
    warn, bad, info = list(kin.warnings), [], list(kin.notes)
    ext, pro = timing["elbow_extension"], timing["forearm_pronation"]
    accel = (ext.start_s, pro.end_s) if ext and pro and pro.end_s > ext.start_s else None
    in_accel = (lambda a, b: accel is not None and a <= accel[1] and b >= accel[0])  # noqa: E731
    gaps = find_gaps(t, 1.0 / fs, q.gap_factor)
    dropped = sum(g.missing for g in gaps)
    gaps_in_accel = [g for g in gaps if in_accel(g.start_s, g.start_s + g.duration_s)]
    longest = max((g.duration_s for g in gaps), default=0.0)
    if longest > q.max_bridge_s:
        bad.append(f"a gap of {longest * 1000:.0f} ms in the data is too long to bridge: paths, loads and "
                   "timing are not reliable")
    if any(g.duration_s > q.max_gap_in_acceleration_s for g in gaps_in_accel):
        bad.append(f"{sum(g.missing for g in gaps_in_accel)} samples missing in the acceleration phase: peaks, "
                   "loads and timing are not reliable")
    elif gaps_in_accel:
        warn.append(f"{sum(g.missing for g in gaps_in_accel)} samples missing in the acceleration phase "
                    f"(bridged, longest {max(g.duration_s for g in gaps_in_accel) * 1000:.0f} ms): peaks may be "
                    "slightly off")
    if dropped and longest <= q.max_bridge_s and len(gaps_in_accel) < len(gaps):
        info.append(f"{dropped - sum(g.missing for g in gaps_in_accel)} samples missing outside the acceleration "
                    f"phase (longest gap {longest * 1000:.0f} ms), bridged")
    clip_bad, clip_warn, unreliable, clipped_runs = _clip_reasons(t, clipped, recovery, in_accel)
    bad += clip_bad
    warn += clip_warn
    for key, lobe in timing.items():
        if lobe is None:
            warn.append(f"no {key.replace('_', ' ')} found in the throw: its chain timing is missing")
    v = residual.relative
    what = (f"the two sensors disagree on the elbow's acceleration by {100 * v:.0f} % of it: a sensor's attitude, "
            "heading, calibration or mount is off (or the sample rate is too low for this throw)")
    if v > q.elbow_residual_bad:
        bad.append(f"{what}: loads and paths are not reliable")
        unreliable = sorted(set(unreliable) | {"loads", "paths"})
    elif v > q.elbow_residual_warn:
        warn.append(f"{what}: loads and paths may be off by 10 % or more")
    return ThrowQuality(
        verdict="bad" if bad else "warn" if warn else "ok", reasons=tuple(bad + warn), n_bad=len(bad),
        info=tuple(info), unreliable=tuple(unreliable), dropped_samples=dropped,
        max_gap_s=float(np.diff(t).max(initial=0.0)), gaps_s=tuple((g.start_s, g.duration_s) for g in gaps),
        dropped_in_acceleration=bool(gaps_in_accel), clipped_runs_s=clipped_runs,
        acceleration_phase_s=accel, elbow_mismatch_rms_m=float(np.sqrt(np.mean(mismatch**2))),
        elbow_mismatch_max_m=float(mismatch.max()), heading_source=kin.heading_source,
        heading_sources=dict(kin.heading_sources), elbow_acceleration_residual=residual.relative)


def _peaks(t: np.ndarray, loads: JointLoads, timing: dict) -> dict[str, Peak]:
    out = {}
    for key, v in load_series(loads).items():
        i = int(np.argmax(v))
        out[key] = Peak(float(v[i]), float(t[i]))
    for key, lobe in timing.items():
        if lobe is not None:
            out[f"{key}_dps"] = Peak(lobe.peak_dps, lobe.peak_s)
    return out


def _mirror_loads(L: JointLoads) -> JointLoads:
    """Back to the left arm's world: forces are polar vectors, torques axial; the signed components keep
    their anatomical meaning (they were computed in the right-arm data)."""
    return JointLoads(mirror_points(L.elbow_force_g_n), -mirror_points(L.elbow_torque_g_nm),
                      mirror_points(L.shoulder_force_g_n), -mirror_points(L.shoulder_torque_g_nm),
                      L.elbow_varus_torque_nm, L.shoulder_internal_rotation_torque_nm)


def _clipping(recording: ArmRecording, settings: AnalysisSettings
              ) -> tuple[ArmRecording, dict[str, np.ndarray], dict[str, GyroRecovery]]:
    """Clipped samples of each sensor (module clipping: the declared range, or the one the data show), and
    each gyroscope's clipped runs reconstructed where the physics allows (``recover_clipped``). Returns the
    recording with the recovered gyroscope samples, the (N,) clipped masks by "<imu>_<sensor>", and the
    recoveries by IMU (only the gyroscopes that clipped)."""
    q, cs = settings.quality, settings.clipping
    gyro_fs = None if q.gyro_range_dps is None else float(np.radians(q.gyro_range_dps))
    acc_fs = None if q.acc_range_g is None else q.acc_range_g * STANDARD_GRAVITY_MPS2
    clipped, recovery, imus = {}, {}, {}
    for name, imu in (("upper_arm", recording.upper_arm), ("forearm", recording.forearm)):
        g = clipped_axes(imu.gyr_rps, gyro_fs, "gyroscope", cs)
        a = clipped_axes(imu.acc_mps2, acc_fs, "accelerometer", cs)
        clipped[f"{name}_gyroscope"], clipped[f"{name}_accelerometer"] = g.any(axis=1), a.any(axis=1)
        if settings.recover_clipped and g.any():
            recovery[name] = recover_gyro(imu.t_s, imu.gyr_rps, g, gyro_fs, cs)
            imu = replace(imu, gyr_rps=recovery[name].gyr_rps)
        imus[name] = imu
    return ArmRecording(imus["upper_arm"], imus["forearm"]), clipped, recovery


#: What a gyroscope's unrecoverable clipping spoils: the upper arm's spin enters every rate (the elbow and
#: the forearm are measured relative to it); the forearm's leaves the upper arm's internal rotation alone.
_THROUGH_GYRO = {
    "upper_arm": ("upper_arm_internal_rotation", "elbow_extension", "forearm_pronation", "loads", "paths"),
    "forearm": ("elbow_extension", "forearm_pronation", "loads", "paths"),
}


def _clip_reasons(t: np.ndarray, clipped: dict[str, np.ndarray], recovery: dict[str, GyroRecovery],
                  in_accel: Callable[[float, float], bool]) -> tuple[list[str], list[str], list[str], dict]:
    """The clipping reasons of one throw window ``t``: (bad, warn, unreliable outputs, runs by sensor)."""
    bad, warn, unreliable, runs_by = [], [], set(), {}
    t0, t1 = float(t[0]), float(t[-1])
    for name, mask in clipped.items():
        runs = runs_s(t, mask)
        if not runs:
            continue
        runs_by[name] = tuple(runs)
        imu, kind = name.rsplit("_", 1)
        what = name.replace("_", " ")
        n = int(mask.sum())
        if kind == "gyroscope" and imu in recovery:
            mine = [r for r in recovery[imu].runs if r.end_s >= t0 and r.start_s <= t1]
            lost = [r for r in mine if not r.recovered]
            got = [r for r in mine if r.recovered]
            if any(in_accel(r.start_s, r.end_s) for r in lost):
                why = "; ".join(sorted({r.reason for r in lost if r.reason}))
                bad.append(f"{what} at its range for {n} samples in the acceleration phase and not recoverable "
                           f"({why}): the rates, loads and paths computed through it are not measured values")
                unreliable.update(_THROUGH_GYRO[imu])
            elif lost:
                warn.append(f"{what} at its range for {n} samples outside the acceleration phase, not recoverable")
            if got:
                top = max(got, key=lambda r: abs(r.peak_rps))
                warn.append(f"{what} at its range ({abs(np.degrees(top.level_rps)):.0f} °/s) for {len(got)} run(s): "
                            f"recovered from the {top.method.replace('+', ' and the ')} (peak {abs(np.degrees(top.peak_rps)):.0f} "
                            f"± {np.degrees(top.sigma_rps):.0f} °/s); rates and loads carry that uncertainty")
        elif any(in_accel(a, b) for a, b in runs):
            bad.append(f"{what} at its range for {n} samples in the acceleration phase: the true peaks were higher "
                       "than measured; rates, loads and paths are not reliable")
            unreliable.update(("loads", "paths") if kind == "accelerometer" else _THROUGH_GYRO[imu])
        else:
            warn.append(f"{what} at its range for {n} samples outside the acceleration phase")
    return bad, warn, sorted(unreliable), runs_by


@dataclass(frozen=True)
class _Mounts:
    """The session's mount check (module mount) and the still windows it indexes."""

    check: MountCheck
    stills: tuple[Window, ...]


def _mount_check(ctx: dict[str, _ImuContext], layout: SessionLayout, t_s: np.ndarray,
                 clipped: dict[str, np.ndarray], settings: AnalysisSettings) -> _Mounts:
    """Strap slip: the mount check over the stills from the alignment posture on (its gyro-propagated attitudes
    are the ones the heading checks use: computed once per session). Without an alignment trial (a reused
    alignment whose start attitudes are known: a live session's later stretch) over all stills, for the
    elbow's position only: no slip is looked for against an alignment not made on this recording."""
    stills = layout.stills[layout.stills.index(layout.neutral):] if layout.neutral is not None else layout.stills
    mount_settings = settings.mount if layout.neutral is not None else \
        replace(settings.mount, max_slips=0, use_elbow_position=False)
    imus = []
    for name in IMUS:
        c = ctx[name]
        R_at = c.gyro_R_at_still()
        imus.append(ImuAtStills(c.imu.gyr_rps, c.imu.acc_mps2, np.stack([c.means.of("gyr_rps", w) for w in stills]),
                                np.stack([R_at[w.i0] for w in stills]), c.alignment.R_seg_imu))
    still_t = np.array([ctx["upper_arm"].means.of("t_s", w) for w in stills])
    chk = mount_check(t_s, stills, still_t, *imus, mount_settings,
                      gyro_clipped=clipped["upper_arm_gyroscope"] | clipped["forearm_gyroscope"],
                      acc_clipped=clipped["upper_arm_accelerometer"] | clipped["forearm_accelerometer"],
                      increments=ctx["upper_arm"].gyro_increments())
    return _Mounts(chk, stills)


def _mount_of_throw(mount: _Mounts | None, pre: Window, post: Window, t_s: np.ndarray, settings: AnalysisSettings
                    ) -> tuple[dict[str, np.ndarray] | None, list[str], list[str], list[str]]:
    """The mounts a throw is analysed with (re-aligned after a slip, None = the trial's) and its strap-slip
    reasons: (R_seg_imu, bad, warn, info). A slip whose best place lies inside the throw's motion and is larger
    than ``max_slip_in_throw_deg`` (≈ 10 % of the varus peak) makes it bad; one that may have happened there
    warns; one before it was re-aligned (info; a warning when the data cannot tell which sensor moved)."""
    if mount is None or pre not in mount.stills or post not in mount.stills:
        return None, [], [], []
    t0_s, t1_s = float(t_s[pre.i1 - 1]), float(t_s[post.i0])
    chk = mount.check
    k, k2 = mount.stills.index(pre), mount.stills.index(post)
    bad, warn, info = [], [], []
    for sl in chk.slips:
        first, last = sl.possible_after_stills
        who = f"the {sl.imu.replace('_', ' ')} sensor" if sl.imu else "a sensor"
        if first < k2 and last >= k:      # it may have happened during this throw's motion
            during = t0_s <= sl.time_s <= t1_s   # its best place (NaN: not known) inside the throw's motion
            what = (f"{who} turned on the arm by {sl.angle_deg:.0f}° between {sl.between_s[0]:.1f} s and "
                    f"{sl.between_s[1]:.1f} s, {'during' if during else 'possibly during'} this throw")
            if during and sl.angle_deg > settings.max_slip_in_throw_deg:
                bad.append(f"{what}: its rates, loads and paths are not reliable")
            else:
                warn.append(f"{what}: loads may be off by a few %")
        elif last < k:                    # before this throw: re-aligned
            what = (f"{who} turned on the arm by {sl.angle_deg:.0f}° between {sl.between_s[0]:.1f} s and "
                    f"{sl.between_s[1]:.1f} s (a strap or sleeve that slipped): re-aligned from the data")
            (info if sl.imu else warn).append(what)
    suspect = [g for g in range(k, k2) if g < chk.motion_suspect.size and chk.motion_suspect[g]]
    if suspect and not bad and not warn:
        warn.append("a sensor may have moved on the arm during this throw (the elbow's angles do not fit the "
                    "joint there): loads may be off")
    return {n: chk.R_seg_imu[n][k] for n in IMUS}, bad, warn, info


def _declared_position(athlete: Athlete, imu: str) -> np.ndarray | None:
    """(3,) the sensor position the caller gave, or None when the athlete's body model says it was left out
    (then the segment holds the population default)."""
    model = athlete.body_model
    if model is not None and model.source(f"{imu}.sensor_position_m") != "measured":
        return None
    return getattr(athlete, imu).sensor_position_m


def _sensor_positions(mount: "_Mounts | None", athlete: Athlete, settings: AnalysisSettings
                      ) -> dict[str, SensorPosition]:
    """Each IMU's position on its segment (module sensor_position), from the mount check's per-throw elbow
    estimates (none without the check: declared or default)."""
    if mount is None:
        elbow, cov, R = np.zeros((0, 2, 3)), np.zeros((0, 2, 3, 3)), {n: np.eye(3) for n in IMUS}
    else:
        elbow, cov = mount.check.elbow_imu_m, mount.check.elbow_cov_m2
        R = {n: mount.check.R_seg_imu[n][0] for n in IMUS}
    return sensor_positions(elbow, cov, R, {n: getattr(athlete, n).length_m for n in IMUS},
                            {n: _declared_position(athlete, n) for n in IMUS},
                            {n: getattr(athlete, n).sensor_position_m for n in IMUS}, settings.sensor_position,
                            None if mount is None else mount.check.elbow_clipped_imu_m,
                            None if mount is None else mount.check.elbow_clipped_cov_m2)


def _cm(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{100 * x:.1f}" for x in v) + ") cm"


def _position_notes(positions: dict[str, SensorPosition]) -> tuple[list[str], list[str], list[str]]:
    """(session warnings, throw warnings, throw info) about the sensor positions used: a default, or a
    declared one the data contradict, costs the loads their accuracy (a warning on every throw); a declared one
    the estimate replaced costs nothing (info)."""
    session, throw, info = [], [], []
    for imu, p in positions.items():
        who = f"the {imu.replace('_', ' ')} sensor"
        if p.source == "default":
            session.append(f"{who}'s position on the arm is not known (not in session.json, and no throw "
                           f"could measure it: too slow, or clipped): the default {_cm(p.position_m)} was used, "
                           "so the loads may be off by tens of %")
            throw.append(f"{who}'s position on the arm is a default, not measured: loads may be off by tens of %")
        elif p.source == "estimated" and p.from_clipped:
            session.append(f"{who}'s position on the arm was measured only from throws with clipped samples "
                           f"{_cm(p.position_m)}: less certain (about 2 cm), so the loads may be off by a few %")
            throw.append(f"{who}'s position was measured only from clipped throws: loads may be off by a few %")
        elif p.disagrees and p.source == "estimated":
            session.append(f"{who}'s declared position {_cm(p.declared_m)} is {100 * p.difference_m:.1f} cm from "
                           f"where the throws put it {_cm(p.estimate_m)}: the data's is used")
            info.append(f"{who}'s position was measured from the throws, not taken from session.json (they "
                        f"disagree by {100 * p.difference_m:.1f} cm)")
        elif p.disagrees:
            session.append(f"{who}'s declared position {_cm(p.declared_m)} is {100 * p.difference_m:.1f} cm from "
                           f"where the throws put it {_cm(p.estimate_m)}: the declared one is used; check "
                           "session.json (the loads move by a few % per cm)")
            throw.append(f"{who}'s declared position is {100 * p.difference_m:.1f} cm from where the throws put "
                         "it: loads may be off")
    return session, throw, info


def _with_reasons(q: ThrowQuality, bad: list[str], warn: list[str], info: list[str],
                  unreliable: tuple[str, ...]) -> ThrowQuality:
    """``q`` with more reasons (the bad ones first, as always) and its verdict recomputed."""
    if not (bad or warn or info):
        return q
    n_bad = q.n_bad + len(bad)
    reasons = q.reasons[:q.n_bad] + tuple(bad) + q.reasons[q.n_bad:] + tuple(warn)
    return replace(q, reasons=reasons, n_bad=n_bad, info=q.info + tuple(info),
                   unreliable=tuple(sorted(set(q.unreliable) | set(unreliable))),
                   verdict="bad" if n_bad else "warn" if reasons else "ok")


def _analyze_throw(layout: SessionLayout, j: int, ctx: dict[str, _ImuContext], clipped: dict[str, np.ndarray],
                   recovery: dict[str, GyroRecovery], mount: "_Mounts | None", positions: dict[str, SensorPosition],
                   position_notes: tuple[list[str], list[str]], athlete: Athlete, settings: AnalysisSettings, fs: float,
                   mirrored: bool) -> ThrowResult:
    """One throw, in right-arm data (``athlete`` already mirrored for a left arm); outputs mirrored back."""
    pre, post = layout.before[j], layout.after[j]
    margin = int(round(settings.segmentation.window_margin_s * fs))
    i0 = max(pre.i1 - margin, pre.i0 + pre.n // 2)
    i1 = min(post.i0 + margin, post.i0 + post.n // 2)
    R_seg_imu, mount_bad, mount_warn, mount_info = _mount_of_throw(mount, pre, post, ctx["upper_arm"].imu.t_s,
                                                                    settings)
    kin = _throw_kinematics(ctx, pre, post, i0, i1, settings, R_seg_imu)
    t = kin.t
    mounts = R_seg_imu or {n: ctx[n].alignment.R_seg_imu for n in IMUS}
    ua, fa = (replace(seg, sensor_position_m=positions[n].in_segment(mounts[n], seg.length_m, n))
              for n, seg in (("upper_arm", athlete.upper_arm), ("forearm", athlete.forearm)))
    athlete = replace(athlete, upper_arm=ua, forearm=fa)
    k = (ua.length_m / float(np.linalg.norm(ua.sensor_position_m))) if settings.upper_arm_k_factor else 1.0
    rates = rotation_rates(kin.R_g_um, kin.R_g_fm, kin.omega_g["upper_arm"], kin.omega_g["forearm"], k_factor=k)
    series = (rates.upper_arm_in_ex_dps, rates.elbow_fx_es_dps, rates.forearm_pn_sn_dps)
    timing = {key: positive_lobe(t, s) for key, s in zip(TIMING_KEYS, series)}
    ir = timing["upper_arm_internal_rotation"]
    release_s = ir.peak_s if ir is not None else None
    loads, motion = _throw_loads(kin, athlete, release_s, fs, settings)
    residual = elbow_acceleration_residual(motion, ua, fa, fs, settings.quality.elbow_residual_band_hz)
    path = arm_path(t, kin.R_g_um, kin.R_g_fm, kin.acc_free_g["upper_arm"], kin.acc_free_g["forearm"],
                    ua.sensor_position_m, fa.sensor_position_m, ua.length_m, fa.length_m, settings.elbow_weight)
    quality = _throw_quality(t, fs, timing, {n: m[i0:i1] for n, m in clipped.items()}, recovery,
                             path.elbow_mismatch_m, kin, settings.quality, residual)
    quality = _with_reasons(quality, mount_bad, mount_warn + position_notes[0], mount_info + position_notes[1],
                            ("loads", "paths", "elbow_extension", "forearm_pronation", "upper_arm_internal_rotation")
                            if mount_bad else ())
    R_g_um, R_g_fm = kin.R_g_um, kin.R_g_fm
    omega_um, omega_fm = kin.omega_g["upper_arm"], kin.omega_g["forearm"]
    if mirrored:
        path = ArmPath(*(mirror_points(getattr(path, f)) for f in
                         ("p_shoulder_g", "p_elbow_g", "p_wrist_g", "p_imu_um_g", "p_imu_fm_g")),
                       path.elbow_mismatch_m)
        R_g_um, R_g_fm = mirror_rotation(R_g_um), mirror_rotation(R_g_fm)
        omega_um, omega_fm = -mirror_points(omega_um), -mirror_points(omega_fm)
        loads_out = _mirror_loads(loads)
    else:
        loads_out = loads
    return ThrowResult(
        index=j, start_s=float(t[0]), end_s=float(t[-1]), t_s=t, rates=rates, timing=timing, path=path,
        R_g_um=R_g_um, R_g_fm=R_g_fm, omega_um_g=omega_um, omega_fm_g=omega_fm,
        peak_forearm_speed_dps=layout.peaks_dps[j], loads=loads_out, peaks=_peaks(t, loads, timing),
        release_s=release_s, quality=quality)


def _context_from_trial(name: str, imu: ImuRecording, layout: SessionLayout, settings: AnalysisSettings,
                        trim: int, warnings: list[str]) -> _ImuContext:
    """Alignment and magnetic reference from this session's own alignment trial."""
    reps = layout.reps
    means = _still_means(imu, layout.stills, trim)
    gyr = imu.gyr_rps[reps.i0:reps.i1] - _bias_series(means, layout.neutral, layout.neutral_after,
                                                       reps.i0, reps.i1)
    al = align_imu(imu.acc_mps2[_interior(layout.neutral, trim)], imu.t_s[reps.i0:reps.i1], gyr,
                   name=f"{name.replace('_', ' ')} sensor")
    if al.direction_ratio > settings.alignment_direction_max_ratio:
        warnings.append(f"alignment trial of the {name.replace('_', ' ')} sensor: the arm went about as far "
                        f"backward as forward ({100 * al.direction_ratio:.0f} %), so which way is forward is a guess: "
                        "if wrong, elbow varus reads as valgus and the paths point away from the target; raise the "
                        "straight arm forward to shoulder height in the repetitions")
    if al.axis_share < 0.9 or al.axis_tilt_deg > 15.0:
        warnings.append(f"alignment trial of the {name.replace('_', ' ')} sensor was not a clean sagittal "
                        f"flexion (share {al.axis_share:.2f}, axis tilt {al.axis_tilt_deg:.0f}°)")
    use_mag = settings.use_magnetometer and imu.mag_ut is not None and \
        float(np.linalg.norm(means.of("mag_ut", layout.neutral))) > 1.0  # µT: a live magnetometer
    # in the neutral posture R_g_seg = I, so R_g_imu = R_seg_imu (ERRATA §3.4.1)
    mag_ref = al.R_seg_imu @ means.of("mag_ut", layout.neutral) if use_mag else None
    return _ImuContext(imu, means, al, mag_ref)


def _context_from_prior(name: str, imu: ImuRecording, prior: "PriorAlignment", mirrored: bool,
                        layout: SessionLayout, trim: int) -> tuple[_ImuContext, np.ndarray | None]:
    """An earlier alignment and magnetic reference (same sensors, same day). The heading comes from the
    magnetometer, or — when the prior also knows the attitude in this recording's first still
    (``R_g_imu_start``: a live session's later stretch, returned too) — from the gyroscope propagated from
    there."""
    R = np.asarray(prior.R_seg_imu[name], dtype=float)
    m = prior.magnetic_reference_g_ut.get(name)
    R_start = (prior.R_g_imu_start or {}).get(name)
    if R_start is None and (imu.mag_ut is None or m is None):
        raise AnalysisError(
            "this session has no alignment trial of its own, and reusing an earlier one needs the "
            "magnetometer (to know where the sensors point): record the alignment trial at the start")
    m = None if m is None or imu.mag_ut is None else np.asarray(m, dtype=float)
    if R_start is not None:
        R_start = np.asarray(R_start, dtype=float)
    if mirrored:
        R = mirror_rotation(R)
        m = None if m is None else mirror_points(m)
        R_start = None if R_start is None else mirror_rotation(R_start)
    return _ImuContext(imu, _still_means(imu, layout.stills, trim),
                       Alignment(R, float("nan"), float("nan"), float("nan")), m), R_start


@dataclass(frozen=True)
class PriorAlignment:
    """An earlier session's alignment, to reuse when a recording has no alignment trial of its own (the same
    sensors on the same athlete, straps untouched — a sensor setup of the day). As a SessionResult reports
    them: ``R_seg_imu[imu]`` (3, 3) and ``magnetic_reference_g_ut[imu]`` (3,) µT, physical frames.

    ``R_g_imu_start``: optionally, each IMU's attitude in the recording's first still window (a live session
    analysing a later stretch of itself knows it): the heading can then be propagated by the gyroscope, as
    in a session with its own trial, instead of needing the magnetometer."""

    R_seg_imu: dict[str, np.ndarray]
    magnetic_reference_g_ut: dict[str, np.ndarray | None]
    R_g_imu_start: dict[str, np.ndarray] | None = None   # (3, 3) each, in the recording's first still window

    @classmethod
    def of(cls, result: "SessionResult") -> "PriorAlignment":
        return cls({k: a.R_seg_imu for k, a in result.alignment.items()}, dict(result.magnetic_reference_g_ut))


def _hand_forward_m(th: ThrowResult, window_s: float = 0.1) -> float | None:
    """How far the hand moved toward the target (+Y, global) relative to the shoulder over the ``window_s``
    before release, m (None: no release found)."""
    if th.release_s is None:
        return None
    i0, i1 = np.searchsorted(th.t_s, [th.release_s - window_s, th.release_s])
    i1 = min(int(i1), th.t_s.size - 1)
    d = th.path.p_wrist_g[:, 1] - th.path.p_shoulder_g[:, 1]
    return float(d[i1] - d[int(i0)])


def _direction_check(throws: list[ThrowResult], min_move_m: float = 0.05) -> tuple[list[ThrowResult], str | None]:
    """The throws' own evidence on which way is forward (issue 11.2): before release the hand moves toward the
    target, +Y of the frame the alignment trial set up. When most throws that move the hand by ``min_move_m``
    move it backward, the trial's forward is reversed (X and Y flipped: elbow varus reads as valgus): a session
    warning, and every throw warns."""
    moves = [m for m in (_hand_forward_m(th) for th in throws) if m is not None and abs(m) >= min_move_m]
    backward = sum(m < 0 for m in moves)
    if not moves or 2 * backward <= len(moves):
        return throws, None
    warning = (f"in {backward} of {len(moves)} throws the hand moved away from the target the alignment trial set "
               "up: its forward is probably backward (elbow varus then reads as valgus, the paths point away from "
               "the target); repeat the alignment trial raising the straight arm forward to shoulder height")
    reason = "the alignment trial's forward disagrees with the throw's direction: loads and paths may be reversed"
    return [replace(th, quality=_with_reasons(th.quality, [], [reason], [], ())) for th in throws], warning


def _mirror_position(p: SensorPosition) -> SensorPosition:
    """A right-arm-data position in the left arm's own segment frame (the sensor's own frame too)."""
    m = lambda v: None if v is None else mirror_points(v)  # noqa: E731
    return replace(p, position_m=m(p.position_m), estimate_m=m(p.estimate_m), se_m=p.se_m,
                   elbow_imu_m=m(p.elbow_imu_m), declared_m=m(p.declared_m))


def _accel_biases(rec: ArmRecording, layout: SessionLayout, trim: int, fs: float, settings: AnalysisSettings
                  ) -> tuple[ArmRecording, dict[str, AccelBias]]:
    """Each accelerometer's field bias from every still of the layout (module accel_bias), and the recording
    with it subtracted where the fit is consistent."""
    out, imus = {}, {}
    durations = np.array([w.n for w in layout.stills], dtype=float) / fs
    for name in IMUS:
        imu = getattr(rec, name)
        means = np.array([still_mean(imu.acc_mps2, w, trim) for w in layout.stills]).reshape(-1, 3)
        out[name] = estimate_accel_bias(means, durations, settings.accel_bias)
        imus[name] = replace(imu, acc_mps2=imu.acc_mps2 - out[name].bias_mps2) if out[name].applied else imu
    return ArmRecording(imus["upper_arm"], imus["forearm"]), out


def analyze_session(recording: ArmRecording, athlete: Athlete = Athlete(),
                    settings: AnalysisSettings = AnalysisSettings(), progress: Progress | None = None,
                    prior: PriorAlignment | None = None, layout: SessionLayout | None = None) -> SessionResult:
    """Analyse a protocol session: find the alignment trial and every throw, and reconstruct each throw.

    recording: both IMUs on one clock (SI units); athlete: segment parameters and handedness.
    progress: optional ``callback(stage, fraction 0–1)``. prior: an earlier session's alignment of the same
    setup, used only when this recording has no alignment trial (its own trial always wins). layout: the
    session layout of ``recording`` when the caller already has it (a live session: found with its
    session-wide thresholds; see segmentation.session_layout). Raises AnalysisError (a readable message) when
    the recording cannot be analysed.
    """
    report = progress or (lambda stage, fraction: None)
    fs = recording.upper_arm.fs_hz
    if fs < settings.min_sample_rate_hz:
        raise AnalysisError(f"sample rate {fs:.0f} Hz is too low to analyse a throw "
                            f"(at least {settings.min_sample_rate_hz:.0f} Hz)")
    recording, clipped, recovery = _clipping(recording, settings)
    mirrored = athlete.handedness == "left"
    rec = mirror_arm(recording) if mirrored else recording
    body = mirror_athlete(athlete) if mirrored else athlete
    report("finding still periods and throws", 0.0)
    if layout is None:
        layout = session_layout(rec, settings.segmentation, alignment_optional=prior is not None)
    trim = int(round(settings.still_trim_s * fs))
    rec, acc_biases = _accel_biases(rec, layout, trim, fs, settings)
    report("aligning sensors to the arm", 0.1)
    warnings: list[str] = []
    if layout.neutral is not None:
        ctx = {name: _context_from_trial(name, imu, layout, settings, trim, warnings)
               for name, imu in (("upper_arm", rec.upper_arm), ("forearm", rec.forearm))}
        ctx = _with_gyro_headings(ctx, layout.stills[layout.stills.index(layout.neutral):],
                                  {name: c.alignment.R_seg_imu for name, c in ctx.items()})
        source = "alignment trial"
    else:
        if prior is None:
            raise AnalysisError("the layout has no alignment trial and no earlier alignment was given")
        found = {name: _context_from_prior(name, imu, prior, mirrored, layout, trim)
                 for name, imu in (("upper_arm", rec.upper_arm), ("forearm", rec.forearm))}
        ctx = _with_gyro_headings({name: c for name, (c, _) in found.items()}, layout.stills,
                                  {name: R_start for name, (_, R_start) in found.items()})
        source = "reused"
        warnings.append("no alignment trial in this session: the alignment of an earlier session with the same "
                        "sensor setup was reused")
    if not layout.throws:
        warnings.append("no throws found: a throw starts from at least 1 s standing still and is much faster "
                        "than the moves between postures")
    mount = None
    if settings.check_mount and layout.throws and len(layout.stills) >= 2 and \
            (layout.neutral is not None or all(c.gyro_R_at_still() is not None for c in ctx.values())):
        report("checking the sensors' mounts", 0.15)
        mount = _mount_check(ctx, layout, rec.t_s, clipped, settings)
        for sl in mount.check.slips:
            who = f"the {sl.imu.replace('_', ' ')} sensor" if sl.imu else "a sensor (which one the data cannot tell)"
            warnings.append(f"{who} turned on the arm by {sl.angle_deg:.0f}° between {sl.between_s[0]:.1f} s and "
                            f"{sl.between_s[1]:.1f} s (a strap or sleeve that slipped): the throws after it were "
                            "re-aligned from the data")
    positions = _sensor_positions(mount, body, settings)
    session_notes, *throw_notes = _position_notes(positions)
    warnings.extend(session_notes)
    throws = []
    for j in range(len(layout.throws)):
        report(f"throw {j + 1} of {len(layout.throws)}", 0.2 + 0.8 * j / len(layout.throws))
        throws.append(_analyze_throw(layout, j, ctx, clipped, recovery, mount, positions, tuple(throw_notes), body, settings,
                                     fs, mirrored))
    throws, reversed_warning = _direction_check(throws)
    if reversed_warning:
        warnings.append(reversed_warning)
    report("done", 1.0)
    t = recording.t_s
    alignment = {k: c.alignment for k, c in ctx.items()}
    if mount is not None and mount.check.slips:   # after a slip: the mounts in force at the end (what a later
        # session reusing this setup's alignment finds on the arm); the trial's figures are kept
        alignment = {k: replace(a, R_seg_imu=mount.check.R_seg_imu[k][-1]) for k, a in alignment.items()}
    mag_refs = {k: c.mag_ref_g for k, c in ctx.items()}
    if mirrored:  # report in the athlete's own (physical) frames
        alignment = {k: replace(a, R_seg_imu=mirror_rotation(a.R_seg_imu)) for k, a in alignment.items()}
        mag_refs = {k: None if m is None else mirror_points(m) for k, m in mag_refs.items()}
        positions = {k: _mirror_position(p) for k, p in positions.items()}
        acc_biases = {k: replace(b, bias_mps2=mirror_points(b.bias_mps2)) for k, b in acc_biases.items()}
    return SessionResult(
        sample_rate_hz=fs, handedness=athlete.handedness, alignment=alignment, alignment_source=source,
        magnetic_reference_g_ut=mag_refs,
        still_windows_s=tuple((float(t[w.i0]), float(t[w.i1 - 1])) for w in layout.stills),
        throws=tuple(throws), warnings=tuple(warnings), sensor_positions=positions, accel_bias=acc_biases)
