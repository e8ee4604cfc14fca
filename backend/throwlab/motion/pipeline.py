"""The one entry point into the analysis core: ``analyze_session``.

recording → (mirror a left arm) → still windows and session layout → gyro biases → alignment → magnetic
reference → per throw: initial attitude → strapdown → frames graph → rotation rates → chain timing →
trajectory → quality. Every stage is a module of its own; this one only wires them.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .alignment import Alignment, align_imu
from .anthropometry import Athlete
from .attitude import strapdown, triad
from .chain_timing import positive_lobe
from .errors import AnalysisError
from .frames import FrameGraph
from .handedness import mirror_arm, mirror_points, mirror_rotation
from .recording import ArmRecording, ImuRecording
from .results import TIMING_KEYS, SessionResult, ThrowQuality, ThrowResult
from .rotations import rotation_rates
from .segmentation import SegmentationSettings, SessionLayout, Window, session_layout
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
    reading (dip within mag_dip_tolerance_deg, field strength within mag_norm_tolerance); otherwise the
    heading is propagated by the gyroscope from the alignment posture.
    """

    segmentation: SegmentationSettings = field(default_factory=SegmentationSettings)
    still_trim_s: float = 0.1
    elbow_weight: float = 0.5
    upper_arm_k_factor: bool = False
    use_magnetometer: bool = True
    mag_dip_tolerance_deg: float = 5.0
    mag_norm_tolerance: float = 0.15
    min_sample_rate_hz: float = 50.0
    gap_factor: float = 1.5          # an interval longer than this × the nominal one is a gap


def _interior(w: Window, trim: int) -> slice:
    t = min(trim, w.n // 4)
    return slice(w.i0 + t, w.i1 - t)


def _mean(x: np.ndarray, w: Window, trim: int) -> np.ndarray:
    return x[_interior(w, trim)].mean(axis=0)


def _bias_series(imu: ImuRecording, a: Window, b: Window, i0: int, i1: int, trim: int) -> np.ndarray:
    """(i1−i0, 3) gyro bias, linear in time between the means of still windows a and b."""
    ba, bb = _mean(imu.gyr_rps, a, trim), _mean(imu.gyr_rps, b, trim)
    ta, tb = _mean(imu.t_s, a, trim), _mean(imu.t_s, b, trim)
    frac = np.clip((imu.t_s[i0:i1] - ta) / max(tb - ta, 1e-9), 0.0, 1.0)[:, None]
    return ba + frac * (bb - ba)


def _horizontal_pair(R_g_imu: np.ndarray, up_imu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A global horizontal axis and its IMU coordinates, the one least aligned with up (for TRIAD)."""
    cands = [(R_g_imu.T @ h, h) for h in (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))]
    return min(cands, key=lambda c: abs(float(c[0] @ up_imu) / np.linalg.norm(up_imu)))


def gyro_attitudes_at_stills(imu: ImuRecording, stills: tuple[Window, ...], R_first: np.ndarray,
                             trim: int) -> list[np.ndarray]:
    """R_g_imu (3, 3) in each still window, propagated by the gyroscope from ``R_first`` in ``stills[0]``
    and re-levelled by the accelerometer in every still (heading kept, tilt from gravity)."""
    out = [R_first]
    for a, b in zip(stills[:-1], stills[1:]):
        i0, i1 = a.i1 - 1, b.i0 + 1
        gyr = imu.gyr_rps[i0:i1] - _bias_series(imu, a, b, i0, i1, trim)
        R_pred = strapdown(imu.t_s[i0:i1], gyr, out[-1])[-1]
        up = _mean(imu.acc_mps2, b, trim)
        h_imu, h_g = _horizontal_pair(R_pred, up)
        out.append(triad(up, h_imu, UP, h_g))
    return out


@dataclass(frozen=True)
class _ImuContext:
    """What the per-throw stage needs of one IMU (mirrored into right-arm data)."""

    imu: ImuRecording
    alignment: Alignment
    mag_ref_g: np.ndarray | None
    gyro_R_at_still: Callable[[], dict[int, np.ndarray]]   # lazily: only without a usable magnetometer


def _initial_attitude(ctx: _ImuContext, pre: Window, settings: AnalysisSettings, trim: int
                      ) -> tuple[np.ndarray, str, str | None]:
    """R_g_imu at the set position, the heading source and a warning if the magnetometer was refused."""
    up = _mean(ctx.imu.acc_mps2, pre, trim)
    warning = None
    if ctx.mag_ref_g is not None:
        m = _mean(ctx.imu.mag_ut, pre, trim)
        dip = np.degrees(np.arccos(np.clip(up @ m / np.linalg.norm(up) / np.linalg.norm(m), -1, 1)))
        dip_ref = np.degrees(np.arccos(np.clip(ctx.mag_ref_g[2] / np.linalg.norm(ctx.mag_ref_g), -1, 1)))
        norm_ratio = np.linalg.norm(m) / np.linalg.norm(ctx.mag_ref_g)
        if abs(dip - dip_ref) <= settings.mag_dip_tolerance_deg and \
                abs(norm_ratio - 1.0) <= settings.mag_norm_tolerance:
            return triad(up, m, UP, ctx.mag_ref_g), "magnetometer", None
        warning = (f"magnetic field at the set position differs from the alignment reading (dip {dip:.0f}° vs "
                   f"{dip_ref:.0f}°, strength ×{norm_ratio:.2f}): heading from the gyroscope instead")
    R = ctx.gyro_R_at_still()[pre.i0]
    return R, "gyroscope", warning


def _gaps(t_s: np.ndarray, dt_nominal: float, factor: float) -> tuple[int, float]:
    dt = np.diff(t_s)
    big = dt > factor * dt_nominal
    missing = int(np.round(dt[big] / dt_nominal).sum() - big.sum())
    return missing, float(dt.max(initial=0.0))


def _analyze_throw(index: int, layout: SessionLayout, j: int, ctx: dict[str, _ImuContext],
                   athlete: Athlete, settings: AnalysisSettings, fs: float, mirrored: bool) -> ThrowResult:
    pre, post = layout.before[j], layout.after[j]
    margin = int(round(settings.segmentation.window_margin_s * fs))
    trim = int(round(settings.still_trim_s * fs))
    i0 = max(pre.i1 - margin, pre.i0 + pre.n // 2)
    i1 = min(post.i0 + margin, post.i0 + post.n // 2)
    t = ctx["upper_arm"].imu.t_s[i0:i1]
    graph = FrameGraph()
    gyr_by_frame, acc_free, reasons, sources = {}, {}, [], set()
    for name in IMUS:
        c = ctx[name]
        gyr = c.imu.gyr_rps[i0:i1] - _bias_series(c.imu, pre, post, i0, i1, trim)
        R0, source, warning = _initial_attitude(c, pre, settings, trim)
        sources.add(source)
        if warning:
            reasons.append(f"{name.replace('_', ' ')} {warning}")
        R_g_imu = strapdown(t, gyr, R0)
        graph.add_transform("g", IMU_FRAME[name], R_g_imu)
        graph.add_transform(SEGMENT_FRAME[name], IMU_FRAME[name], c.alignment.R_seg_imu)
        gyr_by_frame[IMU_FRAME[name]] = gyr
        g_here = float(np.linalg.norm(_mean(c.imu.acc_mps2, pre, trim)))
        acc_free[name] = free_acceleration(R_g_imu, c.imu.acc_mps2[i0:i1], g_here)
    R_g_um, R_g_fm = graph.rotation("g", "um"), graph.rotation("g", "fm")
    omega_imu = {name: np.einsum("nij,nj->ni", graph.rotation("g", IMU_FRAME[name]), gyr_by_frame[IMU_FRAME[name]])
                 for name in IMUS}
    ua = athlete.upper_arm
    k = (ua.length_m / float(np.linalg.norm(ua.sensor_position_m))) if settings.upper_arm_k_factor else 1.0
    rates = rotation_rates(R_g_um, R_g_fm, omega_imu["upper_arm"], omega_imu["forearm"], k_factor=k)
    series = (rates.upper_arm_in_ex_dps, rates.elbow_fx_es_dps, rates.forearm_pn_sn_dps)
    timing = {key: positive_lobe(t, s) for key, s in zip(TIMING_KEYS, series)}
    r_um, r_fm = ua.sensor_position_m, athlete.forearm.sensor_position_m
    if mirrored:  # the athlete's sensor positions are in the left arm's frames; the data are mirrored
        r_um, r_fm = mirror_points(r_um), mirror_points(r_fm)
    path = arm_path(t, R_g_um, R_g_fm, acc_free["upper_arm"], acc_free["forearm"], r_um, r_fm,
                    ua.length_m, athlete.forearm.length_m, settings.elbow_weight)
    omega_um, omega_fm = omega_imu["upper_arm"], omega_imu["forearm"]
    if mirrored:
        path = ArmPath(*(mirror_points(getattr(path, f)) for f in
                         ("p_shoulder_g", "p_elbow_g", "p_wrist_g", "p_imu_um_g", "p_imu_fm_g")),
                       path.elbow_mismatch_m)
        R_g_um, R_g_fm = mirror_rotation(R_g_um), mirror_rotation(R_g_fm)
        omega_um, omega_fm = -mirror_points(omega_um), -mirror_points(omega_fm)
    dropped, max_gap = _gaps(t, 1.0 / fs, settings.gap_factor)
    if dropped:
        reasons.append(f"{dropped} samples missing in the throw (longest gap {max_gap * 1000:.0f} ms)")
    for key, lobe in timing.items():
        if lobe is None:
            reasons.append(f"no {key.replace('_', ' ')} found in the throw")
    mismatch = path.elbow_mismatch_m
    return ThrowResult(
        index=index, start_s=float(t[0]), end_s=float(t[-1]), t_s=t, rates=rates, timing=timing, path=path,
        R_g_um=R_g_um, R_g_fm=R_g_fm, omega_um_g=omega_um, omega_fm_g=omega_fm,
        peak_forearm_speed_dps=layout.peaks_dps[j],
        quality=ThrowQuality(
            verdict="warn" if reasons else "ok", reasons=tuple(reasons), dropped_samples=dropped,
            max_gap_s=max_gap, elbow_mismatch_rms_m=float(np.sqrt(np.mean(mismatch**2))),
            elbow_mismatch_max_m=float(mismatch.max()),
            heading_source="magnetometer" if sources == {"magnetometer"} else "gyroscope"),
    )


def analyze_session(recording: ArmRecording, athlete: Athlete = Athlete(),
                    settings: AnalysisSettings = AnalysisSettings(), progress: Progress | None = None
                    ) -> SessionResult:
    """Analyse a protocol session: find the alignment trial and every throw, and reconstruct each throw.

    recording: both IMUs on one clock (SI units); athlete: segment parameters and handedness.
    progress: optional ``callback(stage, fraction 0–1)``. Raises AnalysisError (a readable message) when the
    recording cannot be analysed.
    """
    report = progress or (lambda stage, fraction: None)
    fs = recording.upper_arm.fs_hz
    if fs < settings.min_sample_rate_hz:
        raise AnalysisError(f"sample rate {fs:.0f} Hz is too low to analyse a throw "
                            f"(at least {settings.min_sample_rate_hz:.0f} Hz)")
    mirrored = athlete.handedness == "left"
    rec = mirror_arm(recording) if mirrored else recording
    report("finding still periods and throws", 0.0)
    layout = session_layout(rec, settings.segmentation)
    trim = int(round(settings.still_trim_s * fs))
    report("aligning sensors to the arm", 0.1)
    ctx: dict[str, _ImuContext] = {}
    warnings: list[str] = []
    alignment: dict[str, Alignment] = {}
    for name, imu in (("upper_arm", rec.upper_arm), ("forearm", rec.forearm)):
        reps = layout.reps
        gyr = imu.gyr_rps[reps.i0:reps.i1] - _bias_series(imu, layout.neutral, layout.neutral_after,
                                                           reps.i0, reps.i1, trim)
        al = align_imu(imu.acc_mps2[_interior(layout.neutral, trim)], imu.t_s[reps.i0:reps.i1], gyr,
                       name=f"{name.replace('_', ' ')} sensor")
        if al.axis_share < 0.9 or al.axis_tilt_deg > 15.0:
            warnings.append(f"alignment trial of the {name.replace('_', ' ')} sensor was not a clean sagittal "
                            f"flexion (share {al.axis_share:.2f}, axis tilt {al.axis_tilt_deg:.0f}°)")
        alignment[name] = al
        use_mag = settings.use_magnetometer and imu.mag_ut is not None and \
            float(np.linalg.norm(_mean(imu.mag_ut, layout.neutral, trim))) > 1.0  # µT: a live magnetometer
        mag_ref = al.R_seg_imu @ _mean(imu.mag_ut, layout.neutral, trim) if use_mag else None
        stills = layout.stills[layout.stills.index(layout.neutral):]

        @functools.cache
        def gyro_heading(imu=imu, al=al, stills=stills) -> dict[int, np.ndarray]:
            return {w.i0: R for w, R in zip(stills, gyro_attitudes_at_stills(imu, stills, al.R_seg_imu, trim))}

        ctx[name] = _ImuContext(imu, al, mag_ref, gyro_heading)
    if not layout.throws:
        warnings.append("no throws found: a throw starts from at least 1 s standing still and is much faster "
                        "than the moves between postures")
    throws = []
    for j in range(len(layout.throws)):
        report(f"throw {j + 1} of {len(layout.throws)}", 0.2 + 0.8 * j / len(layout.throws))
        throws.append(_analyze_throw(j, layout, j, ctx, athlete, settings, fs, mirrored))
    report("done", 1.0)
    t = recording.t_s
    if mirrored:
        alignment = {k: Alignment(mirror_rotation(a.R_seg_imu), a.axis_share, a.axis_tilt_deg, a.amplitude_deg)
                     for k, a in alignment.items()}
    return SessionResult(
        sample_rate_hz=fs, handedness=athlete.handedness, alignment=alignment,
        still_windows_s=tuple((float(t[w.i0]), float(t[w.i1 - 1])) for w in layout.stills),
        throws=tuple(throws), warnings=tuple(warnings))
