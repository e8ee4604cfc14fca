"""The ``throwlab`` command: analyse a session bundle, simulate one; calibrate, serve, stream live.

Heavy modules (numpy, scipy) are imported inside the commands, so ``throwlab --help`` answers at once.
Exit codes: 0 success, 2 bad input or a recording that cannot be analysed (the message says which file,
line or field, or what part of the protocol is missing); nothing is written when a command fails.
"""

from __future__ import annotations

import argparse
import secrets
import sys
import time

import throwlab

from .logs import configure_logging

EPILOG_ANALYZE = """\
A bundle is a folder or a .zip with upper_arm.csv and forearm.csv (x-io sensor CSV: Time (s), Gyroscope
X/Y/Z (deg/s), Accelerometer X/Y/Z (g), optionally Magnetometer X/Y/Z (uT)) sharing one clock, and an
optional session.json with the athlete's body mass, height, sex, handedness and segment parameters (what
is not given is estimated from a published body table: de Leva 1996 unless "body_table" says otherwise) and
the ball held until release (a baseball, 0.145 kg, unless "ball" or "ball_mass_kg" says otherwise).

The recording must start with the alignment trial: at least 3 s standing still in the neutral posture
(arm hanging, elbow straight, palm forward, facing the target), 5 shoulder flexion/extension repetitions
with the elbow straight (arm raised forward first), then still again. Each throw starts from at least 1 s
still in the set position and ends still. Throws are found automatically.

example:  throwlab simulate demo.zip --throws 3 && throwlab analyze demo.zip --json demo.json
"""


class Progress:
    """Progress on stderr when it is a terminal (quiet when piped): one line, rewritten in place."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.t0 = time.perf_counter()

    def __call__(self, stage: str, fraction: float) -> None:
        if self.enabled:
            sys.stderr.write(f"\r\033[K[{fraction * 100:3.0f}%] {stage}")
            sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write(f"\r\033[Kanalysed in {time.perf_counter() - self.t0:.1f} s\n")


def _fail(message: str) -> int:
    print(f"throwlab: error: {message}", file=sys.stderr)
    return 2


def _summary(res) -> str:
    lines = [f"{len(res.throws)} throw(s) found; sample rate {res.sample_rate_hz:.0f} Hz; "
             f"{res.handedness}-handed"]
    for w in res.warnings:
        lines.append(f"  warning: {w}")
    lines.append(f"{'#':>3} {'start s':>9} {'end s':>9} {'IR °/s':>7} {'ext °/s':>7} {'pron °/s':>8} "
                 f"{'varus N·m':>9} {'sh. IR N·m':>10}  {'chain ms (EXT=0)':<18} quality")
    for th in res.throws:
        tm = th.timing
        peak = lambda k: f"{tm[k].peak_dps:.0f}" if tm[k] else "—"  # noqa: E731
        t0 = tm["elbow_extension"].start_s if tm["elbow_extension"] else th.start_s
        order = " ".join(f"{lbl}{1000 * (tm[k].start_s - t0):+.0f}" for lbl, k in (
            ("IR", "upper_arm_internal_rotation"), ("PRO", "forearm_pronation")) if tm[k])
        q = th.quality
        lines.append(f"{th.index:>3} {th.start_s:9.3f} {th.end_s:9.3f} {peak('upper_arm_internal_rotation'):>7} "
                     f"{peak('elbow_extension'):>7} {peak('forearm_pronation'):>8} "
                     f"{th.peaks['elbow_varus_torque_nm'].value:9.1f} "
                     f"{th.peaks['shoulder_internal_rotation_torque_nm'].value:10.1f}  {order:<18} {q.verdict}")
        for i, r in enumerate(q.reasons):
            lines.append(f"      {'bad' if i < q.n_bad else 'warn'}: {r}")
        for r in q.info:
            lines.append(f"      info: {r}")
    return "\n".join(lines)


def _check_finite(res) -> None:
    """Raise NonFiniteResult when a number the table prints is NaN or infinite."""
    import math

    from .formats.results_json import NonFiniteResult

    for i, th in enumerate(res.throws):
        values = {"start_s": th.start_s, "end_s": th.end_s,
                  **{f"kinetics.peaks.{k}.value": p.value for k, p in th.peaks.items()},
                  **{f"timing.{k}.peak_dps": lobe.peak_dps for k, lobe in th.timing.items() if lobe}}
        for key, v in values.items():
            if not math.isfinite(v):
                raise NonFiniteResult(f"throws[{i}].{key}")


def _body_line(athlete, ball_mass_kg: float) -> str:
    """One line on the body model and the ball the loads were computed with."""
    from .formats.bundle import ball_name

    m = athlete.body_model
    ball = ball_name(ball_mass_kg)
    ball_text = "no ball" if ball == "none" else f"{'a ' + ball if ball != 'other' else 'a ball'} of " \
                                                f"{ball_mass_kg:g} kg held until release"
    if m is None:
        return f"body: segment parameters as given; {ball_text}"
    n_est = sum(1 for _, src in m.sources if src == "estimated")
    return (f"body: {m.table} (sex {m.sex}, height {m.height_m:.3f} m {m.height_source}; {n_est} of "
            f"{len(m.sources)} segment values estimated); {ball_text}")


def cmd_analyze(args: argparse.Namespace) -> int:
    from .formats.bundle import load_bundle
    from .formats.errors import InputError
    from .formats.results_json import NonFiniteResult, dumps_fast, session_to_dict, write_json_atomic
    from .motion.errors import AnalysisError
    from .motion.pipeline import analyze_session

    from dataclasses import replace

    from .motion.pipeline import AnalysisSettings

    if not 0.0 <= args.elbow_weight <= 1.0:
        return _fail(f"--elbow-weight {args.elbow_weight:g}: choose a weight from 0 to 1")
    if args.min_throw_peak <= 0:
        return _fail("--min-throw-peak must be positive")
    defaults = AnalysisSettings()
    settings = replace(defaults, elbow_weight=args.elbow_weight, upper_arm_k_factor=args.seed_k_factor,
                       use_magnetometer=not args.ignore_magnetometer,
                       seed_simplified_dynamics=args.seed_simplified_dynamics,
                       segmentation=replace(defaults.segmentation, throw_min_peak_dps=args.min_throw_peak))
    progress = Progress(sys.stderr.isatty() and not args.quiet)
    try:
        bundle = load_bundle(args.bundle)
        for w in bundle.warnings:
            print(f"throwlab: warning: {w}", file=sys.stderr)
        ball = bundle.ball_mass_kg if args.ball_mass is None else args.ball_mass
        if not 0 <= ball <= 1:
            raise InputError("--ball-mass", f"{ball:g} kg: choose a mass from 0 to 1 kg")
        settings = replace(settings, ball_mass_kg=ball)
        result = analyze_session(bundle.recording, bundle.athlete, settings, progress=progress)
    except InputError as e:
        progress.done()
        return _fail(str(e))
    except AnalysisError as e:
        progress.done()
        return _fail(f"{args.bundle}: {e}")
    progress.done()
    to_stdout = args.json == "-"
    try:  # strict JSON and a table of numbers: a NaN is an error, not a result
        if to_stdout:
            sys.stdout.buffer.write(dumps_fast(session_to_dict(result, bundle.athlete, ball, arrays=True)) + b"\n")
            sys.stdout.flush()
        elif args.json:
            write_json_atomic(args.json, session_to_dict(result, bundle.athlete, ball, arrays=True))
        _check_finite(result)
    except NonFiniteResult as e:
        return _fail(f"{args.bundle}: {e}")
    except OSError as e:
        return _fail(f"--json {args.json}: cannot write the results there ({e.strerror or e})")
    table = sys.stderr if to_stdout else sys.stdout    # the JSON alone on stdout, for a pipe
    print(_body_line(bundle.athlete, ball), file=table)
    print(_summary(result), file=table)
    if args.json and not to_stdout:
        print(f"results written to {args.json}")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    import json

    from .formats.bundle import write_bundle
    from .motion.simulate import SimulationSettings, simulate_session

    if not 50 <= args.fs <= 4000:
        return _fail(f"--fs {args.fs:g}: choose a sample rate from 50 to 4000 Hz")
    if args.throws < 0:
        return _fail("--throws must be 0 or more")
    if not 0 <= args.ball_mass <= 1:
        return _fail(f"--ball-mass {args.ball_mass:g}: choose a mass from 0 to 1 kg")
    if args.seed is None:   # a new session each time (a second upload of the same one is a duplicate)
        args.seed = secrets.randbelow(2**31)
    sim = simulate_session(SimulationSettings(fs_hz=args.fs, n_throws=args.throws, seed=args.seed,
                                              handedness="left" if args.left else "right",
                                              with_mag=not args.no_mag, ball_mass_kg=args.ball_mass,
                                              drop_bursts=args.drop_bursts,
                                              independent_drops=args.independent_drops,
                                              sensor_placement=args.placement))
    extra = {"truth.json": json.dumps(sim.truth, separators=(",", ":"))}
    # each sensor's own file: with --independent-drops the two differ in rows (the reader puts them on one clock)
    files = dict(sim.files) if sim.files is not None else {"upper_arm": sim.recording.upper_arm,
                                                           "forearm": sim.recording.forearm}
    if args.uncalibrated:  # per sample: each file through the same true calibrations
        from .motion.recording import ArmRecording

        for name in files:
            raw, extra["calibration.json"] = uncalibrated(ArmRecording(files[name], files[name]), args.seed)
            files[name] = getattr(raw, name)
    write_bundle(args.out, files, sim.athlete, ball_mass_kg=args.ball_mass, extra_files=extra)
    n = sim.recording.upper_arm.n_samples
    if args.uncalibrated:
        print("  raw values, calibration.json holds the true calibration")
    if args.independent_drops:
        print(f"  independent drops: upper_arm.csv {files['upper_arm'].n_samples} rows, forearm.csv "
              f"{files['forearm'].n_samples} rows, {n} instants both hold")
    print(f"simulated {args.throws} throw(s), {n / args.fs:.1f} s at {args.fs:g} Hz, seed {args.seed} → {args.out}")
    return 0


def uncalibrated(recording, seed: int):
    """The recording as raw, uncalibrated sensors would give it, and the bundle's calibration.json text."""
    from .formats.calibration_json import format_calibration_json, imu_calibration_to_json
    from .motion.recording import ArmRecording
    from .motion.simulate_calibration import corrupt, random_calibration_truth

    truths = {"upper_arm": random_calibration_truth(seed * 2 + 1), "forearm": random_calibration_truth(seed * 2 + 2)}
    raw = ArmRecording(corrupt(recording.upper_arm, truths["upper_arm"]), corrupt(recording.forearm, truths["forearm"]))
    text = format_calibration_json({k: imu_calibration_to_json(v) for k, v in truths.items()})
    return raw, text


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="throwlab", description="Analyse overhead throws recorded with two IMUs "
                                "(upper arm and forearm).")
    p.add_argument("--version", action="version", version=f"throwlab {throwlab.__version__}")
    p.add_argument("--log-level", default=None, metavar="LEVEL",
                   help="debug, info, warning (default), error; or THROWLAB_LOG_LEVEL. THROWLAB_LOG_FORMAT=json "
                   "writes one JSON object per line (for log collectors)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    a = sub.add_parser("analyze", help="find every throw in a session bundle and reconstruct it",
                       description="Find every throw in a session bundle and reconstruct its rotation rates, "
                       "kinematic-chain timing and arm path.", epilog=EPILOG_ANALYZE,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("bundle", help="session folder or .zip")
    a.add_argument("--json", metavar="OUT.json", help="write the full results (output contract) here; - for "
                   "stdout (the table then goes to stderr)")
    a.add_argument("--quiet", action="store_true", help="no progress line")
    a.add_argument("--ignore-magnetometer", action="store_true",
                   help="take the heading from the gyroscope even when the files have magnetometer columns")
    a.add_argument("--elbow-weight", type=float, default=0.5, metavar="W",
                   help="weight of the upper-arm estimate in the elbow constraint, seed eq. 38 (default 0.5)")
    a.add_argument("--seed-k-factor", action="store_true",
                   help="scale the upper-arm long-axis rate by the seed's eq. 43 factor (default: rigid body)")
    a.add_argument("--ball-mass", type=float, default=None, metavar="KG",
                   help="mass of the ball held until release, 0 for none (default: session.json's \"ball\" or "
                   "ball_mass_kg, else a baseball, 0.145)")
    a.add_argument("--seed-simplified-dynamics", action="store_true",
                   help="the seed's joint torques (eqs 66/68, joint acceleration ignored) instead of Newton–Euler")
    a.add_argument("--min-throw-peak", type=float, default=400.0, metavar="DPS",
                   help="slowest forearm peak angular speed that counts as a throw, °/s (default 400)")
    a.set_defaults(func=cmd_analyze)
    s = sub.add_parser("simulate", help="write a simulated session bundle with its exact truth",
                       description="Write a protocol-following simulated session (folder, or .zip if OUT ends "
                       "with .zip) with truth.json: the exact results in the output contract.")
    s.add_argument("out", metavar="OUT_BUNDLE")
    s.add_argument("--seed", type=int, default=None,
                   help="random seed (default: a new one each time, printed: the same seed gives the same session)")
    s.add_argument("--throws", type=int, default=3, help="number of throws (default 3)")
    s.add_argument("--fs", type=float, default=1000.0, help="sample rate in Hz (default 1000)")
    s.add_argument("--left", action="store_true", help="a left-handed thrower")
    s.add_argument("--no-mag", action="store_true", help="sensors without magnetometer")
    s.add_argument("--ball-mass", type=float, default=0.0, metavar="KG",
                   help="the simulated thrower holds a ball of this mass until release (a baseball: 0.145; default "
                   "none); written into session.json, so that the analysis uses the same ball")
    s.add_argument("--drop-bursts", type=int, default=0, metavar="N",
                   help="lose N short bursts of samples, as a radio link does (default 0)")
    s.add_argument("--independent-drops", action="store_true",
                   help="each sensor loses its own bursts (two radios): the two files differ in rows")
    s.add_argument("--placement", choices=("skin", "wrist", "random"), default="skin",
                   help="where the sensors sit: fixed skin points (default), the forearm's at the wrist, or "
                   "anywhere around and along each segment")
    s.add_argument("--uncalibrated", action="store_true",
                   help="write raw, uncalibrated sensor values (scale, offset, soft-iron errors) with the true "
                   "calibration.json beside them")
    s.set_defaults(func=cmd_simulate)
    from .cli_calibrate import add_calibrate_parser
    from .cli_server import add_server_parsers
    from .cli_stream import add_stream_parser
    from .cli_token import add_token_parser

    add_calibrate_parser(sub)
    add_server_parsers(sub)
    add_stream_parser(sub)
    add_token_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        configure_logging(args.log_level)
    except ValueError as e:
        return _fail(str(e))
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("throwlab: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
