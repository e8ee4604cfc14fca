"""Accuracy of the analysis against the simulator's exact truth, over many simulated sessions.

Prints, per case (sample rate, handedness, magnetometer), the worst value over all throws and seeds of:
rotation-rate normalised RMSE and peak error, chain-timing onset/peak error, elbow and wrist path RMSE, and
the throws found against those simulated. The issue's bounds are printed beside them.

    python bench/accuracy.py [--seeds 5] [--throws 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "backend"))

from throwlab.evaluation import ROTATIONS, TIMINGS, score_session  # noqa: E402
from throwlab.formats.results_json import session_to_dict  # noqa: E402
from throwlab.motion.pipeline import analyze_session  # noqa: E402
from throwlab.motion.simulate import SimulationSettings, simulate_session  # noqa: E402

CASES = [
    ("1 kHz right, mag", dict(fs_hz=1000.0)),
    ("1 kHz left, mag", dict(fs_hz=1000.0, handedness="left")),
    ("1 kHz right, no mag", dict(fs_hz=1000.0, with_mag=False)),
    ("500 Hz right, mag", dict(fs_hz=500.0)),
    ("250 Hz right, mag", dict(fs_hz=250.0)),
    ("250 Hz left, no mag", dict(fs_hz=250.0, handedness="left", with_mag=False)),
    ("100 Hz right, mag", dict(fs_hz=100.0)),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--throws", type=int, default=3)
    args = ap.parse_args()
    print(f"{'case':<22}{'found':>8}{'nRMSE %':>9}{'peak %':>8}{'onset ms':>10}{'peak ms':>9}"
          f"{'elbow cm':>10}{'wrist cm':>10}{'s/session':>10}")
    print(f"{'bound (1 kHz / 250 Hz)':<22}{'all':>8}{'1.0':>9}{'2.0':>8}{'5 / 8':>10}{'5 / 8':>9}"
          f"{'5.0':>10}{'5.0':>10}")
    for name, kw in CASES:
        found = total = 0
        worst = dict(nrmse=0.0, peak=0.0, onset=0.0, peak_t=0.0, elbow=0.0, wrist=0.0)
        elapsed = 0.0
        for seed in range(args.seeds):
            sim = simulate_session(SimulationSettings(n_throws=args.throws, seed=100 + seed, **kw))
            t0 = time.perf_counter()
            res = analyze_session(sim.recording, sim.athlete)
            elapsed += time.perf_counter() - t0
            n_found, n_true, scores = score_session(session_to_dict(res), sim.truth)
            found += n_found if n_found == n_true else -abs(n_found - n_true)
            total += n_true
            for s in scores:
                worst["nrmse"] = max(worst["nrmse"], *(s.nrmse[k] for k in ROTATIONS))
                worst["peak"] = max(worst["peak"], *(abs(s.peak_error[k]) for k in ROTATIONS))
                worst["onset"] = max(worst["onset"], *(abs(s.timing_error_s[k]["start"]) for k in TIMINGS))
                worst["peak_t"] = max(worst["peak_t"], *(abs(s.timing_error_s[k]["peak"]) for k in TIMINGS))
                worst["elbow"] = max(worst["elbow"], s.path_rmse_m["elbow"])
                worst["wrist"] = max(worst["wrist"], s.path_rmse_m["wrist"])
        print(f"{name:<22}{f'{found}/{total}':>8}{100 * worst['nrmse']:9.2f}{100 * worst['peak']:8.2f}"
              f"{1000 * worst['onset']:10.2f}{1000 * worst['peak_t']:9.2f}{100 * worst['elbow']:10.2f}"
              f"{100 * worst['wrist']:10.2f}{elapsed / args.seeds:10.2f}")


if __name__ == "__main__":
    main()
