"""Speed and memory of the analysis core, against vqf's offline filter measured in the same run.

    python bench/bench_pipeline.py                 # full run: 60 s sessions at 1000 and 250 Hz, 10-min memory run
    python bench/bench_pipeline.py --quick         # smoke run: short sessions, 2 repetitions, 1-min memory run
    python bench/bench_pipeline.py --fs 500 --minutes 5 --repeats 3
    python bench/bench_pipeline.py --profile       # also cProfile analyze_session on the first timing session

(a) Time per sample of ``analyze_session`` against ``vqf.offlineVQF`` run once per IMU on the same 9D data
    (contiguous float64 arrays, Ts = 1/fs), best of ``--repeats`` for both, printed as the ratio
    throwlab / vqf beside its target (≤ 1.0). Simulation and array preparation are outside the timings.
(b) Peak memory of analysing a ``--minutes`` session: the session is simulated in one child process and
    written to a temporary .npz file; a second, fresh child (spawned by a parent that never held the session)
    loads it and runs only the analysis, reporting ru_maxrss, the RSS right before ``analyze_session`` and
    the analysis time. Nothing here asserts: numbers are printed, targets beside them.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pickle
import pstats
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "backend"))

import numpy as np  # noqa: E402

#: The simulated protocol: ≈18.2 s of neutral stand + alignment reps, then ≈9.15 s per throw cycle
#: (seed 0: 1 throw → 27.5 s, 5 → 64.6 s, 63 → 591.7 s).
ALIGNMENT_S = 18.2
THROW_CYCLE_S = 9.15
TARGET_RATIO = 1.0
TARGET_PEAK_MIB = 1024.0
SEED = 0


def n_throws_for(seconds: float) -> int:
    """Number of simulated throws that makes a session last about ``seconds``."""
    return max(1, int(round((seconds - ALIGNMENT_S) / THROW_CYCLE_S)))


def simulate(fs_hz: float, n_throws: int):
    from throwlab.motion.simulate import SimulationSettings, simulate_session
    return simulate_session(SimulationSettings(fs_hz=fs_hz, n_throws=n_throws, seed=SEED))


def rss_mib() -> float:
    """Current resident set size of this process (MiB), from /proc/self/statm."""
    with open("/proc/self/statm") as f:
        resident_pages = int(f.read().split()[1])
    return resident_pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def maxrss_mib() -> float:
    """Peak resident set size of this process so far (MiB); ru_maxrss is in KiB on Linux."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def vqf_inputs(recording, fs_hz: float) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """Per IMU: contiguous float64 gyr (rad/s), acc (m/s²), mag (µT) and Ts (s) for vqf.offlineVQF."""
    out = []
    for imu in (recording.upper_arm, recording.forearm):
        if imu.mag_ut is None:
            raise SystemExit("the simulated session has no magnetometer; the vqf baseline needs 9D data")
        c = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
        out.append((c(imu.gyr_rps), c(imu.acc_mps2), c(imu.mag_ut), 1.0 / fs_hz))
    return out


# ------------------------------------------------------------------------------------------- (a) speed
def time_session(fs_hz: float, seconds: float, repeats: int) -> dict:
    """Best-of-``repeats`` wall times of the pipeline and of vqf (both IMUs) on one simulated session."""
    import vqf
    from throwlab.motion.pipeline import AnalysisSettings, analyze_session

    n_throws = n_throws_for(seconds)
    t0 = time.perf_counter()
    sim = simulate(fs_hz, n_throws)
    sim_s = time.perf_counter() - t0
    rec, athlete = sim.recording, sim.athlete
    inputs = vqf_inputs(rec, fs_hz)
    settings = AnalysisSettings()
    best_tl, best_vqf, found = float("inf"), float("inf"), None
    for _ in range(repeats):  # interleaved, so drifts of the machine hit both alike
        t0 = time.perf_counter()
        result = analyze_session(rec, sim.athlete, settings)
        best_tl = min(best_tl, time.perf_counter() - t0)
        found = len(result.throws)
        t0 = time.perf_counter()
        for gyr, acc, mag, ts in inputs:
            vqf.offlineVQF(gyr, acc, mag, ts, None)
        best_vqf = min(best_vqf, time.perf_counter() - t0)
    del athlete
    n = rec.upper_arm.n_samples
    return dict(fs_hz=fs_hz, n_throws=n_throws, found=found, duration_s=float(rec.t_s[-1] - rec.t_s[0]),
                n=n, sim_s=sim_s, tl_s=best_tl, vqf_s=best_vqf)


def profile_session(fs_hz: float, seconds: float, top: int) -> str:
    """cProfile of one ``analyze_session`` call: top functions by cumulative and by own time."""
    from throwlab.motion.pipeline import analyze_session

    sim = simulate(fs_hz, n_throws_for(seconds))
    analyze_session(sim.recording, sim.athlete)  # warm-up (imports, caches)
    prof = cProfile.Profile()
    prof.enable()
    analyze_session(sim.recording, sim.athlete)
    prof.disable()
    buf = io.StringIO()
    stats = pstats.Stats(prof, stream=buf).strip_dirs()
    buf.write(f"cProfile of analyze_session: {fs_hz:g} Hz, {sim.recording.t_s[-1]:.1f} s, "
              f"{len(sim.plans)} throws\n")
    stats.sort_stats("cumulative").print_stats(top)
    stats.sort_stats("tottime").print_stats(top)
    return buf.getvalue()


# ------------------------------------------------------------------------------------------ (b) memory
def child_simulate(fs_hz: float, n_throws: int, path: str) -> dict:
    """Child: simulate a session, write its arrays (.npz) and athlete (.pkl); report time and peak RSS."""
    t0 = time.perf_counter()
    sim = simulate(fs_hz, n_throws)
    sim_s = time.perf_counter() - t0
    arrays = {}
    for name in ("upper_arm", "forearm"):
        imu = getattr(sim.recording, name)
        arrays.update({f"{name}_t_s": imu.t_s, f"{name}_gyr_rps": imu.gyr_rps,
                       f"{name}_acc_mps2": imu.acc_mps2})
        if imu.mag_ut is not None:
            arrays[f"{name}_mag_ut"] = imu.mag_ut
    np.savez(path + ".npz", **arrays)
    with open(path + ".pkl", "wb") as f:
        pickle.dump(sim.athlete, f)
    return dict(sim_s=sim_s, peak_mib=maxrss_mib(), n=sim.recording.upper_arm.n_samples,
                duration_s=float(sim.recording.t_s[-1] - sim.recording.t_s[0]))


def child_analyse(path: str) -> dict:
    """Child: load a session, then run only the analysis; report RSS before, peak RSS after, time."""
    from throwlab.motion.pipeline import AnalysisSettings, analyze_session
    from throwlab.motion.recording import ArmRecording, ImuRecording

    with np.load(path + ".npz") as z:
        imus = {name: ImuRecording(z[f"{name}_t_s"], z[f"{name}_gyr_rps"], z[f"{name}_acc_mps2"],
                                   z[f"{name}_mag_ut"] if f"{name}_mag_ut" in z.files else None)
                for name in ("upper_arm", "forearm")}
    with open(path + ".pkl", "rb") as f:
        athlete = pickle.load(f)
    recording = ArmRecording(imus["upper_arm"], imus["forearm"])
    settings = AnalysisSettings()
    before, peak_before = rss_mib(), maxrss_mib()
    t0 = time.perf_counter()
    result = analyze_session(recording, athlete, settings)
    analysis_s = time.perf_counter() - t0
    return dict(rss_before_mib=before, peak_before_mib=peak_before, peak_mib=maxrss_mib(),
                analysis_s=analysis_s, found=len(result.throws), n=recording.upper_arm.n_samples)


def run_child(*args: str) -> dict:
    """Run this script in a fresh interpreter with a child flag; its last stdout line is a JSON report."""
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), *args],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"child {' '.join(args)} failed (exit {proc.returncode}):\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def memory_session(fs_hz: float, minutes: float) -> dict:
    n_throws = n_throws_for(minutes * 60.0)
    with tempfile.TemporaryDirectory(prefix="throwlab-bench-") as tmp:
        path = os.path.join(tmp, "session")
        sim = run_child("--child-simulate", path, "--fs", str(fs_hz), "--n-throws", str(n_throws))
        ana = run_child("--child-analyse", path)
    return dict(fs_hz=fs_hz, minutes=minutes, n_throws=n_throws, sim=sim, ana=ana)


# ------------------------------------------------------------------------------------------- printing
def verdict(ok: bool) -> str:
    return "within" if ok else "OVER"


def print_speed(rows: list[dict], repeats: int) -> None:
    print(f"(a) time per sample, best of {repeats}: throwlab analyze_session vs vqf.offlineVQF "
          f"(9D, once per IMU, both IMUs)")
    head = (f"{'fs Hz':>6} {'session s':>9} {'samples/IMU':>11} {'throws':>7} {'throwlab s':>10} "
            f"{'vqf s':>7} {'throwlab us/sa':>14} {'vqf us/sa':>9} {'throwlab/vqf':>12} {'target':>7}")
    print(head)
    print("-" * len(head))
    for r in rows:
        ratio = r["tl_s"] / r["vqf_s"]
        print(f"{r['fs_hz']:>6g} {r['duration_s']:>9.1f} {r['n']:>11,d} {r['found']:>3d}/{r['n_throws']:<3d} "
              f"{r['tl_s']:>10.3f} {r['vqf_s']:>7.3f} {1e6 * r['tl_s'] / r['n']:>14.2f} "
              f"{1e6 * r['vqf_s'] / r['n']:>9.2f} {ratio:>12.3f} {'<= ' + format(TARGET_RATIO, '.1f'):>7}  "
              f"{verdict(ratio <= TARGET_RATIO)}")
    print("  us/sa = microseconds per sample instant (both IMUs together); throws = found/simulated;")
    print("  simulation (not timed above): " +
          ", ".join(f"{r['fs_hz']:g} Hz {r['sim_s']:.2f} s" for r in rows))


def print_memory(m: dict) -> None:
    sim, ana = m["sim"], m["ana"]
    delta = ana["peak_mib"] - ana["rss_before_mib"]
    print(f"(b) memory of analysing a {m['minutes']:g}-min session: {m['fs_hz']:g} Hz, {sim['duration_s']:.1f} s, "
          f"{sim['n']:,d} samples per IMU, {ana['found']}/{m['n_throws']} throws found (fresh child process)")
    rows = [
        ("RSS right before analyze_session", ana["rss_before_mib"], None),
        ("peak RSS (ru_maxrss) before analyze_session", ana["peak_before_mib"], None),
        ("peak RSS (ru_maxrss), total", ana["peak_mib"], ana["peak_mib"] < TARGET_PEAK_MIB),
        ("peak RSS − RSS before (the analysis)", delta, delta < TARGET_PEAK_MIB),
    ]
    for label, v, ok in rows:
        tail = "" if ok is None else f"   target < {TARGET_PEAK_MIB:.0f} MiB  {verdict(ok)}"
        print(f"  {label:<46} {v:>9.1f} MiB{tail}")
    print(f"  {'analysis time':<46} {ana['analysis_s']:>9.2f} s")
    print(f"  {'throughput':<46} {ana['n'] / ana['analysis_s']:>9,.0f} samples/s per IMU "
          f"({2 * ana['n'] / ana['analysis_s']:,.0f} IMU samples/s)")
    print(f"  simulation (separate child, not counted): {sim['sim_s']:.2f} s, peak RSS {sim['peak_mib']:.0f} MiB")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="smoke run: ~30 s sessions, 2 repeats, 1-min memory run")
    p.add_argument("--fs", type=float, nargs="+", default=None,
                   help="sample rates (Hz) for the timing table; the first is also the memory run's "
                        "(default: 1000 250)")
    p.add_argument("--minutes", type=float, default=None, help="memory run's session length (default 10; quick 1)")
    p.add_argument("--seconds", type=float, default=None, help="timing sessions' length (default 60; quick 27)")
    p.add_argument("--repeats", type=int, default=None, help="repetitions, best taken (default 5; quick 2)")
    p.add_argument("--no-memory", action="store_true", help="skip the memory run")
    p.add_argument("--profile", action="store_true",
                   help="also print a cProfile of analyze_session on the first timing session")
    p.add_argument("--child-simulate", metavar="PATH", help=argparse.SUPPRESS)
    p.add_argument("--child-analyse", metavar="PATH", help=argparse.SUPPRESS)
    p.add_argument("--n-throws", type=int, help=argparse.SUPPRESS)
    a = p.parse_args()
    fs_list = a.fs or [1000.0, 250.0]
    if a.child_simulate:
        print(json.dumps(child_simulate(fs_list[0], a.n_throws, a.child_simulate)))
        return
    if a.child_analyse:
        print(json.dumps(child_analyse(a.child_analyse)))
        return
    minutes = a.minutes if a.minutes is not None else (1.0 if a.quick else 10.0)
    seconds = a.seconds if a.seconds is not None else (27.0 if a.quick else 60.0)
    repeats = a.repeats if a.repeats is not None else (2 if a.quick else 5)

    import numpy, scipy, vqf  # noqa: E401, F401  (versions for the header)
    from importlib.metadata import version
    print(f"throwlab pipeline bench  python {sys.version.split()[0]}  numpy {numpy.__version__}  "
          f"scipy {scipy.__version__}  vqf {version('vqf')}  cpus {os.cpu_count()}  seed {SEED}")
    print()
    # The memory run goes first, while this parent is small: a child's ru_maxrss can inherit the peak of the
    # process it was spawned from, so the parent must never have held a large session.
    memory = None if a.no_memory else memory_session(fs_list[0], minutes)
    rows = [time_session(fs, seconds, repeats) for fs in fs_list]
    print_speed(rows, repeats)
    if memory is not None:
        print()
        print_memory(memory)
    if a.profile:
        print()
        print(profile_session(fs_list[0], seconds, 15))


if __name__ == "__main__":
    main()
