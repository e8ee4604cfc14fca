"""The whole process as a user runs it (issue 13.5): ``throwlab analyze BUNDLE --json OUT`` as a fresh process,
against a baseline measured in the same run — a fresh process that reads the same two CSV files with pandas
and runs vqf's offline orientation (9D) on both IMUs. Runs alternate; the best of ``--runs`` of each is kept;
the ratio throwlab / baseline is printed beside its target (≤ 1.0, goal 0.7).

    python bench/bench_whole.py [--throws 12] [--fs 1000] [--runs 3] [--bundle DIR]

The session is simulated first (not timed) unless ``--bundle`` names one.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "backend"), os.environ.get("PYTHONPATH", "")])}

BASELINE = r"""
import sys
import numpy as np
import pandas as pd
from vqf import offlineVQF

for name in ("upper_arm", "forearm"):
    d = pd.read_csv(f"{sys.argv[1]}/{name}.csv")
    t = d.iloc[:, 0].to_numpy()
    gyr = np.ascontiguousarray(np.radians(d.iloc[:, 1:4].to_numpy(dtype=float)))
    acc = np.ascontiguousarray(d.iloc[:, 4:7].to_numpy(dtype=float) * 9.80665)
    mag = np.ascontiguousarray(d.iloc[:, 7:10].to_numpy(dtype=float))
    offlineVQF(gyr, acc, mag, float(np.median(np.diff(t))))
"""


def _timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=ENV, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{cmd[:4]} failed: {r.stderr[-500:]}")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--throws", type=int, default=12)
    ap.add_argument("--fs", type=float, default=1000.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--bundle", type=Path, default=None)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        bundle = args.bundle
        if bundle is None:
            bundle = Path(tmp) / "session"
            subprocess.run([sys.executable, "-m", "throwlab", "simulate", str(bundle), "--throws", str(args.throws),
                            "--fs", str(args.fs), "--seed", "1"], env=ENV, check=True, capture_output=True)
        ours, base = [], []
        for _ in range(args.runs):
            ours.append(_timed([sys.executable, "-m", "throwlab", "analyze", str(bundle), "--json",
                                str(Path(tmp) / "out.json"), "--quiet"]))
            base.append(_timed([sys.executable, "-c", BASELINE, str(bundle)]))
        size = (Path(tmp) / "out.json").stat().st_size
    o, b = min(ours), min(base)
    print(f"throwlab analyze --json ({size / 1e6:.1f} MB of results): {o:.2f} s; pandas read + vqf offline on both "
          f"IMUs: {b:.2f} s (best of {args.runs}, alternated); throwlab / baseline = {o / b:.2f}  target <= 1.0 "
          f"(goal 0.7)  {'within' if o / b <= 1.0 else 'OVER'}")


if __name__ == "__main__":
    main()
