"""Calibration files: one physical IMU's calibration, and a bundle's ``calibration.json``.

One IMU (file units; every section optional, and within a section ``offset_*`` defaults to zeros and
``matrix`` to the identity)::

    {"gyroscope":     {"offset_dps": [bx, by, bz], "matrix": [[..3], [..3], [..3]]},
     "accelerometer": {"offset_g":   [bx, by, bz], "matrix": [[..3], [..3], [..3]]},
     "magnetometer":  {"offset_ut":  [bx, by, bz], "matrix": [[..3], [..3], [..3]]},
     "fit": {"gyroscope": {"date_utc": "...", "source_files": [...], ...residuals}, ...}}

meaning ``calibrated = matrix · (raw − offset)`` (:mod:`throwlab.motion.calibration`); the matrix is
dimensionless, offsets are in the x-io file units (°/s, g = standard gravity, µT) and are converted to SI
(rad/s, m/s², µT) on reading. ``fit`` describes how each section was obtained (free-form per sensor; the
``throwlab calibrate`` command writes date, source files and residuals) and is not needed to apply it.

A bundle's ``calibration.json`` names the IMU: ``{"upper_arm": <one IMU>, "forearm": <one IMU>}`` (either
optional).

Errors are :class:`InputError` naming the file and the JSON path, e.g.
``calibration.json, field "forearm.gyroscope.matrix": must be 3 lists of 3 numbers``.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from datetime import datetime, timezone
from difflib import get_close_matches
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from throwlab.formats.errors import InputError
from throwlab.motion.calibration import AXES, AccelFit, GyroFit, ImuCalibration, MagFit, SensorCalibration
from throwlab.motion.recording import STANDARD_GRAVITY_MPS2

CALIBRATION_FILE = "calibration.json"
IMU_KEYS = ("upper_arm", "forearm")
#: Per section: (offset key, file unit → SI factor, unit for messages).
SECTIONS: dict[str, tuple[str, float, str]] = {
    "gyroscope": ("offset_dps", math.pi / 180.0, "°/s"),
    "accelerometer": ("offset_g", STANDARD_GRAVITY_MPS2, "g"),
    "magnetometer": ("offset_ut", 1.0, "µT"),
}
#: Largest accepted offset per section, file units (each axis): a sensor's full range (±2000 °/s, ±16 g,
#: ±5000 µT). Real biases are a few °/s, < 0.1 g and a few hundred µT; an offset beyond the range the sensor
#: measures is not a calibration (and 1e300 would overflow the analysis).
MAX_ABS_OFFSET: dict[str, float] = {"gyroscope": 2000.0, "accelerometer": 16.0, "magnetometer": 5000.0}
#: Largest condition number accepted for a calibration matrix (a real one is ≈ 1).
MAX_CONDITION = 1e6
#: The scale factors a matrix may apply (its singular values): a real one is within a few % of 1.
SCALE_RANGE = (0.1, 10.0)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _unknown_key(key: str, allowed: Sequence[str], file: str, path: str, what: str) -> InputError:
    hint = get_close_matches(key, allowed, n=1, cutoff=0.6)
    dym = f' (did you mean "{hint[0]}"?)' if hint else ""
    return InputError(file, f"unknown {what}{dym}; expected {', '.join(allowed)}", field=_join(path, key))


def _parse_section(obj: Any, name: str, file: str, path: str) -> SensorCalibration:
    offset_key, to_si, unit = SECTIONS[name]
    if not isinstance(obj, dict):
        raise InputError(file, f'must be an object with "{offset_key}" and "matrix"', field=path)
    for key in obj:
        if key not in (offset_key, "matrix"):
            raise _unknown_key(key, (offset_key, "matrix"), file, path, "key")
    offset = np.zeros(3)
    if offset_key in obj:
        v = obj[offset_key]
        if not (isinstance(v, list) and len(v) == 3 and all(_is_number(x) for x in v)):
            raise InputError(file, f"must be a list of 3 numbers ({unit})", field=_join(path, offset_key))
        limit = MAX_ABS_OFFSET[name]
        if not all(abs(x) <= limit for x in v):
            raise InputError(file, f"an offset of {max(abs(x) for x in v):g} {unit} is not a calibration (at most "
                                   f"±{limit:g} {unit} per axis; the values are in {unit})",
                             field=_join(path, offset_key))
        offset = np.array(v, dtype=float) * to_si
    matrix = np.eye(3)
    if "matrix" in obj:
        v = obj["matrix"]
        fp = _join(path, "matrix")
        if not (isinstance(v, list) and len(v) == 3
                and all(isinstance(r, list) and len(r) == 3 and all(_is_number(x) for x in r) for r in v)):
            raise InputError(file, "must be 3 lists of 3 numbers", field=fp)
        matrix = np.array(v, dtype=float)
        if not (np.abs(matrix) <= SCALE_RANGE[1]).all():  # before the SVD, which huge values overflow
            raise InputError(file, f"an entry of {float(np.abs(matrix).max()):g} is not a calibration: a "
                                   f"calibration matrix is close to the identity", field=fp)
        cond = np.linalg.cond(matrix)
        if not np.isfinite(cond) or cond > MAX_CONDITION:
            raise InputError(file, "the matrix is singular (it would lose a direction); a calibration matrix "
                                   "is close to the identity", field=fp)
        scales = np.linalg.svd(matrix, compute_uv=False)
        if not (SCALE_RANGE[0] <= scales.min() and scales.max() <= SCALE_RANGE[1]):
            raise InputError(file, f"the matrix scales by {scales.min():.3g}–{scales.max():.3g}; a calibration "
                                   f"matrix is close to the identity (scales {SCALE_RANGE[0]:g}–"
                                   f"{SCALE_RANGE[1]:g} accepted)", field=fp)
    return SensorCalibration(offset, matrix)


def parse_imu_calibration(obj: Any, file: str, path: str = "") -> ImuCalibration:
    """One IMU's calibration from parsed JSON.

    Args:
        obj: the decoded JSON value (a dict, see the module docstring).
        file: the file name for messages.
        path: the JSON path of ``obj`` in its file for messages ("" at the top, "forearm" in a bundle's file).

    Returns:
        ImuCalibration in SI units (offsets rad/s, m/s², µT); absent sections are None.

    Raises:
        InputError: not an object, an unknown key, an offset that is not 3 numbers or beyond
            :data:`MAX_ABS_OFFSET`, a matrix that is not 3 × 3 finite numbers, is singular or scales outside
            :data:`SCALE_RANGE`, or a ``fit`` that is not an object or holds NaN / Infinity.
    """
    if not isinstance(obj, dict):
        raise InputError(file, "must be an object with the sections gyroscope, accelerometer, magnetometer",
                         field=path or None)
    allowed = (*SECTIONS, "fit")
    for key in obj:
        if key not in allowed:
            raise _unknown_key(key, allowed, file, path, "section")
    if "fit" in obj and not isinstance(obj["fit"], dict):
        raise InputError(file, "must be an object (how each section was fitted)", field=_join(path, "fit"))
    if "fit" in obj:
        bad = _non_finite_at(obj["fit"], _join(path, "fit"))
        if bad is not None:
            raise InputError(file, "NaN and Infinity are not JSON numbers; write null or a number", field=bad)
    parts = {name: _parse_section(obj[name], name, file, _join(path, name)) for name in SECTIONS if name in obj}
    return ImuCalibration(**parts)


def _non_finite_at(v: Any, path: str) -> str | None:
    """The JSON path of the first NaN or ±Infinity inside ``v`` (free-form JSON), or None."""
    stack = [(v, path)]
    while stack:
        x, p = stack.pop()
        if isinstance(x, float) and not math.isfinite(x):
            return p
        if isinstance(x, dict):
            stack.extend((val, _join(p, str(k))) for k, val in reversed(list(x.items())))
        elif isinstance(x, list):
            stack.extend((val, f"{p}[{i}]") for i, val in reversed(list(enumerate(x))))
    return None


def _loads(content: bytes | str, file: str) -> Any:
    try:
        return json.loads(content)
    except UnicodeDecodeError:
        raise InputError(file, "is not UTF-8 text") from None
    except json.JSONDecodeError as e:
        raise InputError(file, f"not valid JSON: {e.msg} (column {e.colno})", line=e.lineno) from None
    except RecursionError:
        raise InputError(file, "not a calibration file: lists or objects nested too deeply") from None


def parse_bundle_calibration(content: bytes, file: str = CALIBRATION_FILE) -> dict[str, ImuCalibration]:
    """A bundle's ``calibration.json``: per IMU name (``upper_arm``, ``forearm``) its calibration.

    Args:
        content: the file's bytes.
        file: the name for messages.

    Returns:
        dict with the IMUs the file names (either may be absent).

    Raises:
        InputError: not JSON, not an object, an unknown IMU name, or a bad IMU calibration (see
            :func:`parse_imu_calibration`).
    """
    obj = _loads(content, file)
    if not isinstance(obj, dict):
        raise InputError(file, 'must be an object: {"upper_arm": {...}, "forearm": {...}}')
    for key in obj:
        if key not in IMU_KEYS:
            if key in SECTIONS:
                raise InputError(file, 'this looks like one IMU\'s calibration; a bundle\'s file names the IMU: '
                                       '{"upper_arm": {...}, "forearm": {...}}', field=key)
            raise _unknown_key(key, IMU_KEYS, file, "", "IMU")
    return {k: parse_imu_calibration(obj[k], file, k) for k in IMU_KEYS if k in obj}


def _r(x: np.ndarray, digits: int = 10) -> list:
    """Floats rounded to ``digits`` significant digits, as (nested) lists (a float for a scalar)."""
    return np.vectorize(lambda v: float(f"{v:.{digits}g}"), otypes=[float])(np.asarray(x, float)).tolist()


def _d(x: np.ndarray, decimals: int) -> list:
    """Floats rounded to ``decimals`` decimals (residuals: noise-level zeros print as 0.0)."""
    return (np.round(np.asarray(x, float), decimals) + 0.0).tolist()


def imu_calibration_to_json(cal: ImuCalibration, fit_info: dict | None = None) -> dict:
    """The JSON object of one IMU's calibration (file units, see the module docstring).

    Args:
        cal: the calibration (SI); sections that are None are left out.
        fit_info: the ``fit`` object (per section: how it was obtained), or None to leave it out.

    Returns:
        A dict ready for ``json.dump``; offsets and matrices to 12 significant digits.
    """
    out: dict = {}
    for name, (offset_key, to_si, _) in SECTIONS.items():
        c = getattr(cal, name)
        if c is not None:
            out[name] = {offset_key: _r(c.offset / to_si, 12), "matrix": _r(c.matrix, 12)}
    if fit_info is not None:
        out["fit"] = fit_info
    return out


# --------------------------------------------------------------------------------------------- fit summaries
def now_utc() -> str:
    """The current time as ISO 8601 UTC, to the second (for ``date_utc``)."""
    return datetime.now(timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def fit_info(fit: GyroFit | AccelFit | MagFit, source_files: Sequence[str], date_utc: str) -> dict:
    """The ``fit`` entry of one section: date, source files and the fit's residuals (JSON-ready).

    Args:
        fit: a fit result of :mod:`throwlab.motion.calibration`.
        source_files: the recordings' names, in the order given to the fit.
        date_utc: ISO 8601 time of the fit.
    """
    info: dict = {"date_utc": date_utc, "source_files": list(source_files)}
    if isinstance(fit, GyroFit):
        info.update(
            method="bias from still periods (eq. 74); per-axis scale from rotations of known angle, "
                   "solving ||diag(s) theta|| = angle (eq. 75 generalised)",
            angle_rms_error_deg=_d(fit.angle_rms_error_deg, 4), noise_dps=_d(fit.noise_dps, 4),
            rotations=[{"file": source_files[r.recording], "t0_s": _d(r.t0_s, 4), "t1_s": _d(r.t1_s, 4),
                        "axis": ("+" if r.sign > 0 else "-") + AXES[r.axis],
                        "angle_raw_deg": _r(np.degrees(np.linalg.norm(r.theta_raw_rad)), 8),
                        "off_axis_deg": _d(r.off_axis_deg, 3), "angle_error_deg": _d(r.angle_error_deg, 4),
                        "bias_change_dps": _d(r.bias_change_dps, 4)} for r in fit.rotations])
    elif isinstance(fit, AccelFit):
        info.update(
            method="six-orientation min-max (eqs. 76-77) refined by least squares on |a| = g",
            residual_rms_mg=_d(fit.residual_rms_mg, 3), residual_window_max_mg=_d(fit.residual_window_max_mg, 4),
            residual_minmax_mg=_d(fit.residual_minmax_mg, 4),
            windows=[{"file": source_files[w.recording], "t0_s": _d(w.t0_s, 4), "t1_s": _d(w.t1_s, 4),
                      "orientation": w.orientation, "tilt_deg": _d(w.tilt_deg, 3),
                      "residual_mg": _d(w.residual_mg, 4)} for w in fit.windows])
    elif isinstance(fit, MagFit):
        info.update(
            method="ellipsoid fit: symmetric soft-iron matrix + offset (9 parameters), started from the "
                   "diagonal fit (eqs. 78-82)",
            field_strength_ut=_r(fit.field_strength_ut, 8), residual_pct=_d(fit.residual_pct, 4),
            residual_diagonal_pct=_d(fit.residual_diagonal_pct, 4),
            residual_minmax_pct=_d(fit.residual_minmax_pct, 4), coverage=_d(fit.coverage, 4),
            coverage_calibrated=_d(fit.coverage_calibrated, 4), sphere_bins_visited=fit.sphere_bins_visited,
            offset_sd_ut=_d(fit.offset_sd_ut, 4), n_samples=fit.n_samples, warnings=list(fit.warnings))
    else:
        raise TypeError(f"not a fit result: {type(fit).__name__}")
    return info


# -------------------------------------------------------------------------------------------------- files
def read_imu_calibration_file(path: str | os.PathLike) -> tuple[ImuCalibration, dict]:
    """Read and check one IMU's calibration file.

    Returns:
        The calibration (SI) and the decoded JSON object as written (to merge sections into it).

    Raises:
        InputError: missing file, not JSON, a bundle's file (upper_arm/forearm), or a bad calibration.
    """
    file = os.path.basename(os.fspath(path))
    try:
        content = Path(path).read_bytes()
    except FileNotFoundError:
        raise InputError(file, f"file not found: {os.fspath(path)}") from None
    except IsADirectoryError:
        raise InputError(file, f"is a folder, not a calibration file: {os.fspath(path)}") from None
    obj = _loads(content, file)
    if isinstance(obj, dict) and any(k in IMU_KEYS for k in obj):
        raise InputError(file, "is a bundle's calibration (upper_arm/forearm); this needs one IMU's "
                               "calibration file")
    return parse_imu_calibration(obj, file), obj


_NUMBER_LIST_RE = re.compile(r"\[\s*([-+0-9.eE]+(?:\s*,\s*[-+0-9.eE]+)*)\s*\]")


def format_calibration_json(obj: dict) -> str:
    """JSON text with 2-space indents and each list of numbers (offset, matrix row) on one line."""
    text = json.dumps(obj, indent=2, ensure_ascii=False)
    return _NUMBER_LIST_RE.sub(lambda m: "[" + ", ".join(x.strip() for x in m.group(1).split(",")) + "]",
                               text) + "\n"


def write_calibration_json(path: str | os.PathLike, obj: dict) -> None:
    """Write ``obj`` (see :func:`format_calibration_json`) atomically: a reader never sees half a file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(format_calibration_json(obj))
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
