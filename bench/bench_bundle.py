"""Reading session bundles: the speed of a valid long session, the memory of a zip bomb (nothing asserted).

    python bench/bench_bundle.py            # 10 min at 1 kHz, a 200 MiB bomb; ~1 min
    python bench/bench_bundle.py --quick    # 2 min at 1 kHz, a 50 MiB bomb

(a) ``load_bundle`` of a valid session (two 10-column x-io CSVs at 1 kHz, same clock, as a .zip and as a
    folder), best of ``--repeats``, each in a fresh child process (its peak RSS from ``wait4``). Baseline, in
    the same kind of child: numpy's C reader (``np.loadtxt``) on the two files' bodies, read from disk — the
    least any reader must do; the ratio shows what unzipping, streaming in 1 MiB pieces, the checks and the
    clock cost on top. Target: ratio ≤ 2.
(b) The audit's zip bomb (issue 12): the header, one valid row, then ``--bomb-mib`` MiB of "0" lines, under the
    per-file limit. Peak RSS of a fresh child that reads it (refused at line 3), minus the peak of a child that
    only imports the reader. Target: < 64 MiB (before the streaming reader: ~10 bytes per unpacked byte).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import textwrap
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
BACKEND = HERE.parent / "backend"
sys.path.insert(0, str(BACKEND))

TARGET_RATIO = 2.0
TARGET_BOMB_MIB = 64.0


def write_session(folder: Path, minutes: float) -> None:
    """Two sensor files of a synthetic session (noise around rest; the reader's speed does not depend on the
    motion) and a session.json, as a folder and as ``folder.zip``."""
    import numpy as np

    from throwlab.formats.bundle import write_bundle
    from throwlab.motion.anthropometry import Athlete
    from throwlab.motion.recording import ArmRecording, ImuRecording

    n = int(minutes * 60 * 1000)
    rng = np.random.default_rng(0)
    t = np.arange(n) / 1000.0

    def imu() -> ImuRecording:
        return ImuRecording(t, rng.normal(0, 0.5, (n, 3)), rng.normal(0, 0.3, (n, 3)) + [0, 0, 9.81],
                            rng.normal(0, 1.0, (n, 3)) + [20, 0, -40])

    rec = ArmRecording(imu(), imu())
    write_bundle(folder, rec, Athlete())
    write_bundle(folder.with_suffix(".zip"), rec, Athlete())


#: A child prints its own peak RSS at exit (its ru_maxrss would carry this process's peak at the fork over).
PRINT_PEAK = """
import atexit
def _peak():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            print("PEAK_KB", line.split()[1])
atexit.register(_peak)
"""


def child(code: str) -> tuple[str, float]:
    """Run ``code`` in a fresh Python with the repository's backend first on the path; (stdout, peak MiB)."""
    env = {**os.environ, "PYTHONPATH": str(BACKEND)}
    r = subprocess.run([sys.executable, "-c", PRINT_PEAK + textwrap.dedent(code)], capture_output=True,
                       text=True, env=env)
    if r.returncode:
        raise RuntimeError(f"child failed ({r.returncode}): {r.stdout}{r.stderr}")
    out, peak_kb = r.stdout.rsplit("PEAK_KB", 1)
    return out, int(peak_kb.split()[0]) / 1024


def time_load(path: Path) -> tuple[float, float]:
    out, peak = child(f"""
        import time
        from throwlab.formats.bundle import load_bundle
        t = time.perf_counter(); b = load_bundle({str(path)!r}); print(time.perf_counter() - t)
    """)
    return float(out), peak


def time_loadtxt(folder: Path) -> tuple[float, float]:
    out, peak = child(f"""
        import io, time
        import numpy as np
        t = time.perf_counter()
        for name in ("upper_arm.csv", "forearm.csv"):
            with open({str(folder)!r} + "/" + name, "rb") as f:
                f.readline()
                np.loadtxt(f, delimiter=",", comments=None, dtype=np.float64, ndmin=2)
        print(time.perf_counter() - t)
    """)
    return float(out), peak


def write_bomb(path: Path, mib: int) -> None:
    from throwlab.formats.xio_csv import XIO_COLUMNS

    row = b"0,0,0,0,0,0,1,20,0,40\n"
    header = (",".join(XIO_COLUMNS) + "\n").encode()
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        with zf.open("upper_arm.csv", "w", force_zip64=True) as f:
            f.write(header + row)
            for _ in range(mib):
                f.write(b"0\n" * (1 << 19))
        zf.writestr("forearm.csv", header + row + b"0.001,0,0,0,0,0,1,20,0,40\n")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--minutes", type=float, default=None, help="valid session length (default 10; quick 2)")
    p.add_argument("--bomb-mib", type=int, default=None, help="the bomb's unpacked MiB (default 200; quick 50)")
    p.add_argument("--repeats", type=int, default=None, help="best of (default 5; quick 2)")
    a = p.parse_args()
    minutes = a.minutes if a.minutes is not None else (2.0 if a.quick else 10.0)
    bomb_mib = a.bomb_mib if a.bomb_mib is not None else (50 if a.quick else 200)
    repeats = a.repeats if a.repeats is not None else (2 if a.quick else 5)

    with tempfile.TemporaryDirectory(prefix="bench-bundle-") as tmp:
        folder = Path(tmp) / "session"
        write_session(folder, minutes)
        size_mb = sum(f.stat().st_size for f in folder.iterdir()) / 1e6
        print(f"(a) load_bundle of a valid {minutes:g}-min session at 1 kHz ({size_mb:.0f} MB of CSV), best of "
              f"{repeats}, fresh process each")
        base = min(time_loadtxt(folder) for _ in range(repeats))
        print(f"    baseline np.loadtxt of both bodies: {base[0]:.2f} s, peak {base[1]:.0f} MiB")
        for what, path in (("zip", folder.with_suffix(".zip")), ("folder", folder)):
            best = min(time_load(path) for _ in range(repeats))
            ratio = best[0] / base[0]
            print(f"    {what:<6} {best[0]:.2f} s, peak {best[1]:.0f} MiB → ÷ baseline {ratio:.2f}   "
                  f"target ≤ {TARGET_RATIO:g}   {'OK' if ratio <= TARGET_RATIO else 'OVER'}")

        bomb = Path(tmp) / "bomb.zip"
        write_bomb(bomb, bomb_mib)
        print(f"\n(b) the zip bomb: {bomb.stat().st_size / 1e3:.0f} kB unpacking to {bomb_mib} MiB")
        _, imports = child("import throwlab.formats.bundle, numpy")
        out, peak = child(f"""
            from throwlab.formats import InputError, load_bundle
            try:
                load_bundle({str(bomb)!r})
            except InputError as e:
                print(e)
        """)
        grew = peak - imports
        print(f"    refused: {out.strip()}")
        print(f"    peak {peak:.0f} MiB, imports alone {imports:.0f} MiB → the bomb cost {grew:.0f} MiB   "
              f"target < {TARGET_BOMB_MIB:g} MiB   {'OK' if grew < TARGET_BOMB_MIB else 'OVER'}")


if __name__ == "__main__":
    main()
