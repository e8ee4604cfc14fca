"""Throughput of the live line parser (``throwlab.live.protocol.LineParser.feed``), nothing asserted.

    python bench/bench_live_parser.py            # 2 kHz simulated session, ≈ 74 000 lines, 5 repeats
    python bench/bench_live_parser.py --quick    # 1 kHz, ≈ 37 000 lines, 3 repeats

The stream is the simulator's session without throws (``simulate_session(SimulationSettings(fs_hz, n_throws=0,
seed=0))``), written by ``recording_to_lines``: both sensors with seq and magnetometer (12 fields, ~100
bytes a line). Timed, best of R runs, a fresh parser each run:

- the whole stream in one ``feed``; in 64 KiB and in 4 KiB chunks (a serial read is a few KiB at most);
- the same with CRLF line ends, without magnetometer (9 fields), and with 1 % bad lines mixed in (the
  per-line path takes every line of a chunk's group that holds a bad one).

Baseline, run alongside: ``np.loadtxt`` (numpy's C reader) on the same clean lines, ``usecols`` = the 11
numeric columns — the conversion alone, without any checking. The ratio is parser / loadtxt lines per second.
Target: ≥ 100 000 lines/s (2 sensors × 2 kHz × 20 headroom = 80 000 needed).
"""

from __future__ import annotations

import argparse
import io
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "backend"))

import numpy as np  # noqa: E402

TARGET_LINES_PER_S = 100_000


def best_time(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def feed_all(data: bytes, chunk: int | None) -> int:
    from throwlab.live.protocol import LineParser

    parser = LineParser()
    if chunk is None:
        parser.feed(data)
    else:
        for i in range(0, len(data), chunk):
            parser.feed(data[i:i + chunk])
    return parser.stats.lines_ok


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="1 kHz session, 3 repeats")
    ap.add_argument("--fs", type=float, default=None, help="sample rate of the simulated session (default 2000)")
    ap.add_argument("--repeats", type=int, default=None)
    args = ap.parse_args()
    fs_hz = args.fs or (1000.0 if args.quick else 2000.0)
    repeats = args.repeats or (3 if args.quick else 5)

    from throwlab.live.protocol import recording_to_lines
    from throwlab.motion.recording import ImuRecording
    from throwlab.motion.simulate import SimulationSettings, simulate_session

    rec = simulate_session(SimulationSettings(fs_hz=fs_hz, n_throws=0, seed=0)).recording
    lines = list(recording_to_lines(rec.upper_arm, rec.forearm))
    clean = b"".join(lines)
    n = len(lines)
    no_mag = b"".join(recording_to_lines(*(ImuRecording(r.t_s, r.gyr_rps, r.acc_mps2, None)
                                          for r in (rec.upper_arm, rec.forearm))))
    rng = np.random.default_rng(0)
    bad_kinds = [b"upper_arm,1,0.5,1,2\n", b"forearm,,0.5,1,2,x,4,5,6,7,8,9\n", b"UA,,nan,1,2,3,4,5,6,7,8,9\n",
                 b"\x00\xff\x13garbage\n"]
    noisy_lines = list(lines)
    for k, i in enumerate(sorted(rng.choice(n, n // 100, replace=False).tolist(), reverse=True)):
        noisy_lines.insert(i, bad_kinds[k % len(bad_kinds)])
    noisy = b"".join(noisy_lines)

    print(f"stream: {n} lines ({fs_hz:g} Hz × 2 sensors, {rec.upper_arm.n_samples / fs_hz:.1f} s), "
          f"{len(clean) / n:.0f} bytes/line; best of {repeats}")
    t_base = best_time(lambda: np.loadtxt(io.BytesIO(clean), delimiter=",", usecols=range(1, 12),
                                          comments="#"), repeats)
    base = n / t_base
    print(f"baseline np.loadtxt (11 numeric columns, no checks): {base:12,.0f} lines/s")
    print(f"{'case':<34}{'lines/s':>12}{'ratio':>8}{'target':>10}")
    cases = [
        ("whole stream, one feed", clean, None),
        ("64 KiB chunks", clean, 65536),
        ("4 KiB chunks", clean, 4096),
        ("4 KiB chunks, CRLF", clean.replace(b"\n", b"\r\n"), 4096),
        ("4 KiB chunks, no magnetometer", no_mag, 4096),
        ("4 KiB chunks, 1 % bad lines", noisy, 4096),
        ("64 KiB chunks, 1 % bad lines", noisy, 65536),
    ]
    for name, data, chunk in cases:
        n_lines = data.count(b"\n")
        t = best_time(lambda: feed_all(data, chunk), repeats)
        rate = n_lines / t
        ok = "ok" if rate >= TARGET_LINES_PER_S else "MISSED"
        print(f"{name:<34}{rate:12,.0f}{rate / base:8.2f}{ok:>10}")
    print(f"(target ≥ {TARGET_LINES_PER_S:,} lines/s; the ratio is to np.loadtxt on the clean lines)")


if __name__ == "__main__":
    main()
