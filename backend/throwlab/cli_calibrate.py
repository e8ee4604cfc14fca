"""``throwlab calibrate {gyro,accel,mag}``: fit one sensor of one IMU from x-io recordings (seed appendix A.2).

Wire it into the main parser with :func:`add_calibrate_parser`. The command reads the recordings, fits, prints
the residuals, and merges its section into ``--out`` (the other sections of an existing file are kept as they
are), writing atomically. Exit code 2 with ``throwlab: error: …`` on bad input or a recording that cannot
determine the parameters; nothing is written then. Heavy modules are imported inside the command.
"""

from __future__ import annotations

import argparse
import os
import sys
import textwrap

SENSOR_SECTION = {"gyro": "gyroscope", "accel": "accelerometer", "mag": "magnetometer"}

PROTOCOLS = {
    "gyro": "Per axis: hold the IMU still (at least 1 s; 10 s is better), rotate it about one sensor axis "
            "through a known angle (e.g. 20 revolutions on a rig: --angle-deg 7200), hold it still again. "
            "One recording per axis, or one with the three rotations separated by still periods. Gives bias "
            "and per-axis scale.",
    "accel": "Hold the IMU still (at least 1 s each) with each sensor axis in turn pointing straight up and "
             "straight down: six orientations, in one or several recordings, any order (rest it on the faces "
             "of a square block). Gives bias and per-axis scale (six-orientation min–max, refined).",
    "mag": "Away from metal and electronics, rotate the IMU slowly through as many orientations as possible "
           "while keeping it in one spot (about a minute). Gives the hard-iron offset and the soft-iron "
           "matrix; a recording turned about one axis only is refused.",
}

DESCRIPTION = ("Fit one sensor's calibration (calibrated = M · (raw − offset)) from x-io CSV recordings of one "
               "IMU and merge it into the IMU's calibration file (its other sections are kept). The protocols "
               "(seed appendix A.2):")


def _description(sensors: tuple[str, ...], intro: str) -> str:
    """The intro and each sensor's protocol, wrapped for an 80-column terminal."""
    parts = [textwrap.fill(intro, 80), ""]
    for k in sensors:
        parts.append(textwrap.fill(PROTOCOLS[k], 80, initial_indent=f"  {k:<7}", subsequent_indent=" " * 9))
    return "\n".join(parts)


EPILOG = """\
examples:
  throwlab calibrate gyro x.csv y.csv z.csv --angle-deg 7200 --out imu1.json
  throwlab calibrate accel six_faces.csv --out imu1.json
  throwlab calibrate mag tumble.csv --out imu1.json
"""


def _fail(message: str) -> int:
    print(f"throwlab: error: {message}", file=sys.stderr)
    return 2


def _gyro_table(fit, names) -> str:
    import numpy as np

    lines = [f"gyroscope: {len(fit.rotations)} rotation(s) from {len(names)} recording(s)"
             + (f", {fit.n_ignored_moves} handling move(s) ignored" if fit.n_ignored_moves else ""),
             f"  {'axis':<5} {'offset °/s':>11} {'scale':>10} {'eq. 75':>10} {'noise °/s':>10}"]
    for i, a in enumerate("XYZ"):
        lines.append(f"  {a:<5} {np.degrees(fit.calibration.offset[i]):+11.4f} {fit.scale[i]:10.6f} "
                     f"{fit.scale_eq75[i]:10.6f} {fit.noise_dps[i]:10.4f}")
    lines.append(f"  {'rotation':<24} {'axis':>4} {'raw °':>10} {'error °':>9} {'off-axis °':>10} "
                 f"{'drift °/s':>9}")
    for r in fit.rotations:
        where = f"{names[r.recording]} {r.t0_s:.1f}–{r.t1_s:.1f} s"
        lines.append(f"  {where:<24} {('+' if r.sign > 0 else '-') + 'XYZ'[r.axis]:>4} "
                     f"{np.degrees(np.linalg.norm(r.theta_raw_rad)):10.2f} {r.angle_error_deg:+9.3f} "
                     f"{r.off_axis_deg:10.2f} {np.linalg.norm(r.bias_change_dps):9.4f}")
    lines.append(f"  calibrated angle RMS error {fit.angle_rms_error_deg:.3f}° (0 with one rotation per axis: "
                 f"then exactly determined)")
    return "\n".join(lines)


def _accel_table(fit, names) -> str:
    from .motion.recording import STANDARD_GRAVITY_MPS2

    lines = [f"accelerometer: {len(fit.windows)} still window(s) from {len(names)} recording(s)"
             + (f", {fit.n_ignored_windows} ignored (magnitude far from g)" if fit.n_ignored_windows else ""),
             f"  {'axis':<5} {'offset mg':>10} {'scale':>10}"]
    for i, a in enumerate("XYZ"):
        lines.append(f"  {a:<5} {fit.calibration.offset[i] / STANDARD_GRAVITY_MPS2 * 1e3:+10.2f} "
                     f"{fit.calibration.matrix[i, i]:10.6f}")
    lines.append(f"  {'window':<24} {'up':>4} {'tilt °':>7} {'|a|−g mg':>9}")
    for w in fit.windows:
        where = f"{names[w.recording]} {w.t0_s:.1f}–{w.t1_s:.1f} s"
        lines.append(f"  {where:<24} {w.orientation:>4} {w.tilt_deg:7.2f} {w.residual_mg:+9.3f}"
                     + ("" if w.used_for_minmax else "  (refinement only)"))
    lines.append(f"  residual |a|−g: {fit.residual_rms_mg:.2f} mg RMS over samples, window means within "
                 f"{fit.residual_window_max_mg:.3f} mg (min–max alone: {fit.residual_minmax_mg:.3f} mg)")
    return "\n".join(lines)


def _mag_table(fit, names, min_coverage: float) -> str:
    c = fit.calibration
    lines = [f"magnetometer: {fit.n_samples} samples from {len(names)} recording(s); field strength "
             f"{fit.field_strength_ut:.2f} µT",
             f"  {'axis':<5} {'offset µT':>10} {'± µT':>7}   soft-iron matrix"]
    for i, a in enumerate("XYZ"):
        lines.append(f"  {a:<5} {c.offset[i]:+10.3f} {fit.offset_sd_ut[i]:7.3f}   "
                     + " ".join(f"{v:+9.5f}" for v in c.matrix[i]))
    lines.append(f"  field-norm residual: {fit.residual_pct:.2f} % RMS (diagonal fit, eqs. 78–82: "
                 f"{fit.residual_diagonal_pct:.2f} %; min–max guess: {fit.residual_minmax_pct:.2f} %)")
    lines.append(f"  coverage {fit.coverage:.3f} before, {fit.coverage_calibrated:.3f} after the fit (rule: both "
                 f"≥ {min_coverage:g}; full sphere 0.333), "
                 f"{fit.sphere_bins_visited}/24 sphere bins visited")
    for w in fit.warnings:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Run ``throwlab calibrate``; returns the exit code (0, or 2 on bad input)."""
    import math

    from .formats.calibration_json import (
        fit_info,
        imu_calibration_to_json,
        now_utc,
        read_imu_calibration_file,
        write_calibration_json,
    )
    from .formats.errors import InputError
    from .formats.xio_csv import read_xio_csv
    from .motion.calibration import (
        AccelFitSettings,
        CalibrationError,
        ImuCalibration,
        MagFitSettings,
        fit_accelerometer,
        fit_gyroscope,
        fit_magnetometer,
    )

    section = SENSOR_SECTION[args.sensor]
    names = [os.path.basename(r) for r in args.recordings]
    if args.sensor == "gyro":
        if not (math.isfinite(args.angle_deg) and args.angle_deg >= 360):
            return _fail(f"--angle-deg {args.angle_deg:g}: give the total angle of each rotation in degrees, at "
                         f"least 360 (one revolution; 20 revolutions = 7200 are better)")
    if args.sensor == "mag" and args.field_ut is not None and not (math.isfinite(args.field_ut)
                                                                   and 1 <= args.field_ut <= 1000):
        return _fail(f"--field-ut {args.field_ut:g}: give the local field strength in µT (Earth: 25–65)")
    if args.sensor == "accel" and not (math.isfinite(args.gravity) and 9.7 <= args.gravity <= 9.9):
        return _fail(f"--gravity {args.gravity:g}: give the local gravity in m/s² (9.78–9.84 on Earth)")
    out_dir = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(out_dir):
        return _fail(f"--out {args.out}: the folder {out_dir} does not exist")
    try:
        existing = None
        if os.path.exists(args.out):
            _, existing = read_imu_calibration_file(args.out)
        recs = [read_xio_csv(p) for p in args.recordings]
        if args.sensor == "gyro":
            fit = fit_gyroscope(recs, math.radians(args.angle_deg))
            table = _gyro_table(fit, names)
        elif args.sensor == "accel":
            fit = fit_accelerometer(recs, AccelFitSettings(gravity_mps2=args.gravity))
            table = _accel_table(fit, names)
        else:
            mag_settings = MagFitSettings(field_strength_ut=args.field_ut)
            fit = fit_magnetometer(recs, mag_settings)
            table = _mag_table(fit, names, mag_settings.min_coverage)
    except InputError as e:
        return _fail(str(e))
    except CalibrationError as e:
        who = names[e.recording] if e.recording is not None else ", ".join(names)
        return _fail(f"{who}: {section}: {e}")
    info = fit_info(fit, names, now_utc())
    if args.sensor == "gyro":
        info["angle_deg"] = args.angle_deg
    elif args.sensor == "accel":
        info["gravity_mps2"] = args.gravity
    new = imu_calibration_to_json(ImuCalibration(**{section: fit.calibration}))[section]
    merged = dict(existing) if existing else {}
    kept = [k for k in ("gyroscope", "accelerometer", "magnetometer") if k in merged and k != section]
    merged[section] = new
    fits = dict(merged.get("fit", {}))
    fits[section] = info
    merged["fit"] = fits
    order = [k for k in ("gyroscope", "accelerometer", "magnetometer", "fit") if k in merged]
    write_calibration_json(args.out, {k: merged[k] for k in order})
    print(table)
    print(f"{section} written to {args.out}" + (f" (kept {', '.join(kept)})" if kept else ""))
    return 0


def add_calibrate_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``calibrate`` (with ``gyro``, ``accel``, ``mag``) on the main parser's subparsers.

    Every sensor's parser sets ``func=cmd_calibrate``; returns the ``calibrate`` parser.
    """
    c = subparsers.add_parser("calibrate", help="fit one sensor's calibration from calibration recordings",
                              description=_description(tuple(PROTOCOLS), DESCRIPTION), epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = c.add_subparsers(dest="sensor", required=True, metavar="SENSOR")
    helps = {"gyro": "gyroscope: still → rotation through a known angle about one axis → still, per axis",
             "accel": "accelerometer: still with each axis up and down (six orientations)",
             "mag": "magnetometer: slow rotation through as many orientations as possible, in one spot"}
    for sensor, section in SENSOR_SECTION.items():
        p = sub.add_parser(sensor, help=helps[sensor], formatter_class=argparse.RawDescriptionHelpFormatter,
                           description=_description((sensor,), f"Fit the {section} calibration of one IMU."),
                           epilog=EPILOG)
        p.add_argument("recordings", nargs="+", metavar="RECORDING.csv", help="x-io CSV recording(s) of the IMU")
        p.add_argument("--out", required=True, metavar="CAL.json",
                       help="the IMU's calibration file; the section is merged in if it exists")
        if sensor == "gyro":
            p.add_argument("--angle-deg", type=float, required=True, metavar="DEG",
                           help="the known total angle of each rotation, degrees (20 rev. = 7200)")
        if sensor == "accel":
            p.add_argument("--gravity", type=float, default=9.80665, metavar="M/S2",
                           help="local gravity the calibrated sensor reads at rest (default 9.80665)")
        if sensor == "mag":
            p.add_argument("--field-ut", type=float, metavar="UT",
                           help="normalise to this field strength, µT (default: the sensor's own mean)")
        p.set_defaults(func=cmd_calibrate)
    c.set_defaults(func=cmd_calibrate)
    return c


def main(argv: list[str] | None = None) -> int:
    """``python -m throwlab.cli_calibrate calibrate …``: the command alone (as ``throwlab calibrate``)."""
    p = argparse.ArgumentParser(prog="throwlab")
    add_calibrate_parser(p.add_subparsers(dest="command", required=True, metavar="COMMAND"))
    args = p.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
