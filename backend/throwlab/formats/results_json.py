"""The output contract (docs/output_contract.md): a SessionResult as JSON-ready dicts, and its writer.

Names, units and meanings of the contract's fields are fixed; extra fields may be added. Values are rounded
to what the physics can support (µs, 0.001 °/s, 0.01 mm) to keep files small.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import orjson
from scipy.spatial.transform import Rotation

from ..motion.anthropometry import SEGMENT_PARAMETERS, SEGMENTS, TABLE_CITATIONS, Athlete
from ..motion.dynamics import BALL_BEYOND_WRIST_M, load_series
from ..motion.results import SessionResult, ThrowResult
from ..motion.sensor_position import SensorPosition
from .bundle import ball_name

ROTATION_KEYS = {"upper_arm_in_ex": "upper_arm_in_ex_dps", "elbow_fx_es": "elbow_fx_es_dps",
                 "forearm_pn_sn": "forearm_pn_sn_dps"}


def _r(x: np.ndarray, decimals: int, arrays: bool = False) -> list | np.ndarray:
    """``x`` rounded: a (nested) list, or with ``arrays`` a C-contiguous float64 array holding the same values
    (orjson's ``OPT_SERIALIZE_NUMPY`` writes it to the same JSON text without a Python float per value)."""
    r = np.round(np.asarray(x, dtype=float), decimals)
    return np.ascontiguousarray(r) if arrays else r.tolist()


def _f(x: float, decimals: int) -> float | None:
    """A rounded float, or None (JSON null) for NaN (e.g. trial diagnostics of a reused alignment)."""
    return None if not np.isfinite(x) else round(float(x), decimals)


def _wxyz(R: np.ndarray) -> np.ndarray:
    """(N, 4) scalar-first unit quaternions of rotations (N, 3, 3), sign-continuous in time."""
    q = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]
    flip = np.cumprod(np.where(np.einsum("ij,ij->i", q[1:], q[:-1]) < 0, -1.0, 1.0))
    q[1:] *= flip[:, None]
    return q


def kinetics_to_dict(th: ThrowResult, arrays: bool = False) -> dict:
    """The contract's ``kinetics``: six series on ``time_s`` (magnitudes in N and N·m, the varus and
    internal-rotation torques signed), ``peaks`` (value and time of each maximum, and of each rotation rate),
    and the global-frame vectors the 3-D view draws as arrows. ``arrays``: see :func:`throw_to_dict`."""
    L = th.loads
    out: dict = {k: _r(v, 3, arrays) for k, v in load_series(L).items()}
    out["peaks"] = {k: {"value": round(p.value, 3), "time_s": round(p.time_s, 6)} for k, p in th.peaks.items()}
    out["vectors_g"] = {"elbow_force_n": _r(L.elbow_force_g_n, 2, arrays),
                        "elbow_torque_nm": _r(L.elbow_torque_g_nm, 3, arrays),
                        "shoulder_force_n": _r(L.shoulder_force_g_n, 2, arrays),
                        "shoulder_torque_nm": _r(L.shoulder_torque_g_nm, 3, arrays)}
    out["release_s"] = None if th.release_s is None else round(th.release_s, 6)
    return out


def throw_to_dict(th: ThrowResult, arrays: bool = False) -> dict:
    """One throw in the output contract. With ``arrays`` the per-sample series are rounded numpy arrays
    instead of lists (same values; for orjson with ``OPT_SERIALIZE_NUMPY``, which writes the same JSON
    ~5× sooner, without millions of Python floats — the live path's ≤ 100 ms)."""
    q = th.quality
    return {
        "index": th.index,
        "start_s": round(th.start_s, 6),
        "end_s": round(th.end_s, 6),
        "time_s": _r(th.t_s, 6, arrays),
        "rotations_dps": {k: _r(getattr(th.rates, a), 3, arrays) for k, a in ROTATION_KEYS.items()},
        "elbow_angle_deg": _r(th.rates.elbow_angle_deg, 3, arrays),
        "timing": {k: (None if lobe is None else {
            "start_s": round(lobe.start_s, 6), "end_s": round(lobe.end_s, 6), "peak_s": round(lobe.peak_s, 6),
            "peak_dps": round(lobe.peak_dps, 3), "open_start": lobe.open_start, "open_end": lobe.open_end})
            for k, lobe in th.timing.items()},
        "trajectory_m": {
            "shoulder": _r(th.path.p_shoulder_g, 5, arrays),
            "elbow": _r(th.path.p_elbow_g, 5, arrays),
            "wrist": _r(th.path.p_wrist_g, 5, arrays),
            "upper_arm_imu": _r(th.path.p_imu_um_g, 5, arrays),
            "forearm_imu": _r(th.path.p_imu_fm_g, 5, arrays),
        },
        "attitude_wxyz": {"upper_arm": _r(_wxyz(th.R_g_um), 6, arrays), "forearm": _r(_wxyz(th.R_g_fm), 6, arrays)},
        "peak_forearm_speed_dps": round(th.peak_forearm_speed_dps, 3),
        "kinetics": kinetics_to_dict(th, arrays),
        "quality": {
            "verdict": q.verdict, "reasons": list(q.reasons), "problems": list(q.reasons[:q.n_bad]),
            "notes": list(q.reasons[q.n_bad:]), "info": list(q.info),
            "unreliable": list(q.unreliable), "dropped_samples": q.dropped_samples,
            "max_gap_s": round(q.max_gap_s, 6),
            "gaps_s": [[round(a, 6), round(d, 6)] for a, d in q.gaps_s],
            "dropped_in_acceleration": q.dropped_in_acceleration,
            "clipped_s": {k: [[round(a, 6), round(b, 6)] for a, b in runs] for k, runs in q.clipped_runs_s.items()},
            "acceleration_phase_s": None if q.acceleration_phase_s is None else
            [round(q.acceleration_phase_s[0], 6), round(q.acceleration_phase_s[1], 6)],
            "elbow_mismatch_rms_m": round(q.elbow_mismatch_rms_m, 5),
            "elbow_mismatch_max_m": round(q.elbow_mismatch_max_m, 5),
            "elbow_acceleration_residual": _f(q.elbow_acceleration_residual, 4),
            "heading_source": q.heading_source, "heading_sources": dict(q.heading_sources),
        },
    }


def athlete_to_dict(athlete: Athlete) -> dict:
    """The contract's ``athlete``: the body parameters the loads were computed with (session.json's
    ``"athlete"`` units: kg, m, kg·m²; inertia about the centre of mass, segment axes X, Y, Z) and
    ``body_model``: the table (its name and citation), sex, height and, per value, "measured" or "estimated";
    ``body_model`` is null for an athlete whose segments the caller set directly (no table involved)."""
    def seg(s) -> dict:
        return {"length_m": round(float(s.length_m), 5), "mass_kg": round(float(s.mass_kg), 5),
                "com_from_proximal_m": round(float(s.com_from_proximal_m), 5),
                "inertia_com_kgm2": _r(s.inertia_com_kgm2, 7), "sensor_position_m": _r(s.sensor_position_m, 5)}

    m = athlete.body_model
    model = None if m is None else {
        "table": m.table, "citation": TABLE_CITATIONS[m.table], "sex": m.sex,
        "height_m": round(float(m.height_m), 4), "hand_length_m": round(float(m.hand_length_m), 5),
        "sources": {"height_m": m.height_source,
                    **{name: {k: m.source(f"{name}.{k}") for k in SEGMENT_PARAMETERS} for name in SEGMENTS}}}
    return {"body_mass_kg": round(float(athlete.body_mass_kg), 3), "handedness": athlete.handedness,
            "upper_arm": seg(athlete.upper_arm), "forearm": seg(athlete.forearm), "body_model": model}


def ball_to_dict(mass_kg: float) -> dict:
    """The contract's ``ball``: which ball (``"baseball"``, ``"softball"``, ``"none"`` or ``"other"``), its
    mass, and where it is held: a point mass on the forearm's long axis beyond the wrist until each throw's
    ``kinetics.release_s`` (the peak of upper-arm internal rotation)."""
    return {"name": ball_name(mass_kg), "mass_kg": round(float(mass_kg), 4),
            "beyond_wrist_m": BALL_BEYOND_WRIST_M, "held_until": "release"}


#: the body model's word for each sensor-position source: declared = measured; from the throws (the data's
#: own estimate, motion/sensor_position.py); the population default = estimated
POSITION_SOURCE = {"declared": "measured", "estimated": "from the throws", "default": "estimated"}


def sensor_position_to_dict(p: SensorPosition) -> dict:
    """One IMU's position on its segment in the output contract (m, segment frame, from the proximal joint)."""
    v = lambda x, nd=4: None if x is None else _r(x, nd)  # noqa: E731
    return {"position_m": _r(p.position_m, 4), "source": p.source, "estimate_m": v(p.estimate_m),
            "standard_error_m": v(p.se_m, 5), "throws_used": p.n_throws,
            "estimated_from_clipped_throws": p.from_clipped, "declared_m": v(p.declared_m),
            "declared_distance_from_estimate_m": None if p.difference_m is None else round(p.difference_m, 4),
            "disagrees": p.disagrees}


def session_to_dict(res: SessionResult, athlete: Athlete | None = None, ball_mass_kg: float | None = None,
                    arrays: bool = False) -> dict:
    """The whole session in the output contract; with ``athlete`` and ``ball_mass_kg`` (what the analysis was
    given) also the contract's ``athlete`` and ``ball`` objects (:func:`athlete_to_dict`,
    :func:`ball_to_dict`). ``arrays``: the throws' series as numpy arrays (for :func:`dumps_fast`)."""
    out = {
        "sample_rate_hz": round(res.sample_rate_hz, 6),
        "handedness": res.handedness,
        "alignment": {seg: {"R_seg_imu": _r(a.R_seg_imu, 9), "axis_share": _f(a.axis_share, 4),
                            "axis_tilt_deg": _f(a.axis_tilt_deg, 3), "amplitude_deg": _f(a.amplitude_deg, 2),
                            "magnetic_reference_g_ut": None if res.magnetic_reference_g_ut.get(seg) is None
                            else _r(res.magnetic_reference_g_ut[seg], 4)}
                      for seg, a in res.alignment.items()},
        "alignment_source": res.alignment_source,
        "still_windows_s": [[round(a, 6), round(b, 6)] for a, b in res.still_windows_s],
        "warnings": list(res.warnings),
    }
    if res.sensor_positions is not None:
        out["sensor_positions"] = {imu: sensor_position_to_dict(p) for imu, p in res.sensor_positions.items()}
    if res.accel_bias is not None:
        out["accelerometer_bias"] = {imu: {"bias_mps2": _r(b.bias_mps2, 5), "standard_error_mps2": _r(b.se_mps2, 5),
                                           "gravity_mps2": round(b.g_mps2, 5), "applied": b.applied,
                                           "reason": b.reason, "stills_used": b.n_stills,
                                           "rms_residual_mps2": None if not np.isfinite(b.rms_residual_mps2)
                                           else round(b.rms_residual_mps2, 5)}
                                     for imu, b in res.accel_bias.items()}
    if athlete is not None:
        out["athlete"] = athlete_to_dict(athlete)
        for seg, p in (res.sensor_positions or {}).items():   # the position the loads were computed with
            out["athlete"][seg]["sensor_position_m"] = _r(p.position_m, 5)
            if out["athlete"]["body_model"] is not None:
                out["athlete"]["body_model"]["sources"][seg]["sensor_position_m"] = POSITION_SOURCE[p.source]
    if ball_mass_kg is not None:
        out["ball"] = ball_to_dict(ball_mass_kg)
    out["throws"] = [throw_to_dict(th, arrays) for th in res.throws]
    return out


class NonFiniteResult(ValueError):
    """A result holds NaN or ±Infinity, which JSON cannot carry (``json.dumps`` would write the invalid tokens
    ``NaN`` / ``Infinity``); ``path`` names the first such value, e.g. ``throws[0].kinetics.peaks.x.value``."""

    def __init__(self, path: str) -> None:
        self.path = path
        super().__init__(f"the results hold a value that is not a finite number (NaN or infinity) at {path}; "
                         f"the recording or the athlete's parameters are outside what the analysis handles")


def find_non_finite(obj, path: str = "") -> str | None:
    """The path of the first NaN or ±Infinity in a JSON-ready value (dicts, lists, floats, numpy arrays), or
    None when it is strict JSON."""
    stack = [(obj, path)]
    while stack:
        x, p = stack.pop()
        if isinstance(x, float):
            if not np.isfinite(x):
                return p or "the top level"
        elif isinstance(x, np.ndarray):
            if x.dtype.kind == "f" and not np.isfinite(x).all():
                return f"{p}[{int(np.flatnonzero(~np.isfinite(x.ravel()))[0])}]"
        elif isinstance(x, dict):
            stack.extend((v, f"{p}.{k}" if p else str(k)) for k, v in reversed(list(x.items())))
        elif isinstance(x, (list, tuple)):
            stack.extend((v, f"{p}[{i}]") for i, v in reversed(list(enumerate(x))))
    return None


def dumps_strict(obj, **kwargs) -> str:
    """``json.dumps(obj, allow_nan=False, **kwargs)``: strict JSON, the output contract's only form.

    Raises:
        NonFiniteResult: ``obj`` holds NaN or ±Infinity (named by its path).
    """
    try:
        return json.dumps(obj, allow_nan=False, **kwargs)
    except ValueError:
        where = find_non_finite(obj)
        if where is None:
            raise
        raise NonFiniteResult(where) from None


def dumps_fast(obj) -> bytes:
    """Strict, compact JSON of ``obj`` by orjson, numpy arrays included (``session_to_dict(..., arrays=True)``):
    the same JSON as :func:`dumps_strict` apart from number formatting, ~10× sooner for a long session. orjson
    would write NaN as null, so non-finite values are looked for first (fast on arrays).

    Raises:
        NonFiniteResult: ``obj`` holds NaN or ±Infinity (named by its path).
    """
    where = find_non_finite(obj)
    if where is not None:
        raise NonFiniteResult(where)
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)


def write_json_atomic(path: str | os.PathLike, obj: dict) -> None:
    """Write ``obj`` as strict JSON (:func:`dumps_fast`) to ``path`` through a temporary file: a reader never
    sees half a file.

    Raises:
        NonFiniteResult: ``obj`` holds NaN or ±Infinity; nothing is written.
    """
    text = dumps_fast(obj)
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a results file is as readable as any other
        with os.fdopen(fd, "wb") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
