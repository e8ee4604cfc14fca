"""Accuracy and verdicts of the analysis on the faults real wearables have, against the simulator's truth.

For each fault (clean — also with 15 mg accelerometer bias and consumer-grade noise —, independent drops, slow / sudden / carried magnetic disturbance, pro-intensity
clipping, strap slip), over several seeds: the worst rotation-rate nRMSE and peak error, chain-timing error
(onset and peak), elbow-varus and shoulder-IR torque peak errors, wrist path RMSE, and the verdicts the
throws got (ok / warn / bad; "WRONG but ok" counts throws outside evaluation.OK_TOLERANCE that were "ok",
which must be 0). Outputs a throw's quality marks "unreliable" (computed through an unrecoverable fault) are
left out of the error columns and counted in the verdicts instead: the columns are what is published as
measured. The reference column "no mag" is the same session analysed without the
magnetometer (what a disturbed session should come close to).

    python bench/faults.py [--seeds 4] [--throws 5] [--fs 1000] [--only NAME]
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import Counter
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "backend"))

from throwlab.evaluation import ROTATIONS, TIMINGS, match_throws, score_throw, within_ok_tolerance  # noqa: E402
from throwlab.formats.results_json import session_to_dict  # noqa: E402
from throwlab.motion.errors import AnalysisError  # noqa: E402
from throwlab.motion.pipeline import AnalysisSettings, analyze_session  # noqa: E402
from throwlab.motion.simulate import (MagneticDisturbance, SensorSpec, SimulationSettings, StrapSlip,  # noqa: E402
                                      simulate_session)

PRO_GYRO = SensorSpec(range=2000.0, noise_density=0.005, bias_sd=0.5, bias_walk=0.002)
FAULTS = {
    "clean": dict(),
    "clean, accel bias 15 mg": dict(acc=SensorSpec(range=100.0, noise_density=150e-6, bias_sd=0.015)),
    "clean, consumer noise": dict(gyro=SensorSpec(range=4000.0, noise_density=0.015, bias_sd=1.0, bias_walk=0.01),
                                  acc=SensorSpec(range=100.0, noise_density=400e-6, bias_sd=0.02)),
    "independent drops": dict(independent_drops=True, drop_bursts=40),
    "mag slow 30 % (world)": dict(mag_disturbance=MagneticDisturbance(onset_s=22.0, rise_s=30.0, fraction=0.3)),
    "mag slow 30 % (carried)": dict(mag_disturbance=MagneticDisturbance(onset_s=22.0, rise_s=30.0, fraction=0.3,
                                                                       carried=True)),
    "mag step 40 %": dict(mag_disturbance=MagneticDisturbance(onset_s=30.0, rise_s=0.0, fraction=0.4)),
    "clipping ±2000 °/s, pro": dict(gyro=PRO_GYRO, intensity=1.4),
    "strap slip 8° forearm": dict(strap_slip=StrapSlip(imu="forearm", angle_deg=8.0)),
    "strap slip 8° upper arm": dict(strap_slip=StrapSlip(imu="upper_arm", angle_deg=8.0)),
}


def _worst(values) -> float:
    vals = [abs(v) for v in values if v is not None and not math.isnan(v)]
    return max(vals) if vals else float("nan")


def run(name: str, kw: dict, seeds: int, throws: int, fs: float, settings: AnalysisSettings) -> dict:
    verdicts: Counter = Counter()
    rows = dict(nrmse=[], peak=[], onset=[], peak_t=[], varus=[], ir=[], wrist=[])
    found = total = 0
    for seed in range(seeds):
        sim = simulate_session(SimulationSettings(fs_hz=fs, n_throws=throws, seed=300 + seed, **kw))
        try:
            res = session_to_dict(analyze_session(sim.recording, sim.athlete, settings))
        except AnalysisError as e:
            verdicts[f"refused: {e}"] += throws
            continue
        pairs = match_throws(res["throws"], sim.truth["throws"])
        found += len(res["throws"])
        total += len(sim.truth["throws"])
        verdicts.update(th["quality"]["verdict"] for th in res["throws"])
        for est, tr in pairs:
            s = score_throw(est, tr)
            if est["quality"]["verdict"] == "ok" and not within_ok_tolerance(s):
                verdicts["WRONG but ok"] += 1
            # what is published as measured: outputs the quality marks unreliable are counted apart
            bad_out = set(est["quality"].get("unreliable", ()))
            if bad_out:
                verdicts["unreliable: " + ", ".join(sorted(bad_out))] += 1
            rot = [k for k, tk in zip(ROTATIONS, TIMINGS) if tk not in bad_out]
            tim = [k for k in TIMINGS if k not in bad_out]
            rows["nrmse"].append(max((s.nrmse[k] for k in rot), default=float("nan")))
            rows["peak"].append(_worst(s.peak_error[k] for k in rot))
            rows["onset"].append(_worst(s.timing_error_s[k]["start"] for k in tim))
            rows["peak_t"].append(_worst(s.timing_error_s[k]["peak"] for k in tim))
            if "loads" not in bad_out:
                rows["varus"].append(s.load_peak_error["elbow_varus_torque_nm"])
                rows["ir"].append(s.load_peak_error["shoulder_internal_rotation_torque_nm"])
            if "paths" not in bad_out:
                rows["wrist"].append(s.path_rmse_m["wrist"])
    return dict(found=f"{found}/{total}", verdicts=dict(verdicts), **{k: _worst(v) for k, v in rows.items()})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--throws", type=int, default=5)
    ap.add_argument("--fs", type=float, default=1000.0)
    ap.add_argument("--only", help="run only the faults whose name contains this")
    args = ap.parse_args()
    print(f"{'fault':<26}{'analysis':<9}{'found':>7}{'nRMSE %':>9}{'peak %':>8}{'onset ms':>9}{'peak ms':>8}"
          f"{'varus %':>8}{'IR tq %':>8}{'wrist cm':>9}  verdicts")
    for name, kw in FAULTS.items():
        if args.only and args.only not in name:
            continue
        variants = [("default", AnalysisSettings())]
        if "mag" in name:
            variants.append(("no mag", replace(AnalysisSettings(), use_magnetometer=False)))
        for label, settings in variants:
            r = run(name, kw, args.seeds, args.throws, args.fs, settings)
            print(f"{name:<26}{label:<9}{r['found']:>7}{100 * r['nrmse']:9.2f}{100 * r['peak']:8.2f}"
                  f"{1000 * r['onset']:9.1f}{1000 * r['peak_t']:8.1f}{100 * r['varus']:8.2f}{100 * r['ir']:8.2f}"
                  f"{100 * r['wrist']:9.1f}  {r['verdicts']}", flush=True)


if __name__ == "__main__":
    main()
