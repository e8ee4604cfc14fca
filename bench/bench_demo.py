"""How long ``throwlab demo`` takes to answer HTTP (simulate, analyse and store three weeks of sessions, then
serve), against ``throwlab serve`` on an empty database measured in the same run (the server's own start-up):
the ratio is what seeding costs. Target: the demo answers within 60 s on a 2-core machine (issue 13.6 wants
seconds, with seeding in the background).

    python bench/bench_demo.py [--runs 2]
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "backend"), os.environ.get("PYTHONPATH", "")]),
       "THROWLAB_ADMIN_PASSWORD": ""}


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _time_to_answer(args: list[str], port: int, timeout_s: float = 600.0) -> float:
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "throwlab", *args, "--port", str(port)], env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while time.perf_counter() - t0 < timeout_s:
            try:
                if httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1).status_code == 200:
                    return time.perf_counter() - t0
            except httpx.HTTPError:
                pass
            if proc.poll() is not None:
                raise RuntimeError(f"{args[0]} exited with {proc.returncode}")
            time.sleep(0.05)
        raise RuntimeError(f"{args[0]} did not answer within {timeout_s:.0f} s")
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=2)
    args = ap.parse_args()
    demo, serve = [], []
    for _ in range(args.runs):   # alternated
        with tempfile.TemporaryDirectory() as tmp:
            serve.append(_time_to_answer(["serve", "--db", str(Path(tmp) / "empty.db")], _port()))
        with tempfile.TemporaryDirectory() as tmp:
            demo.append(_time_to_answer(["demo", "--dir", str(Path(tmp) / "demo")], _port()))
    d, s = min(demo), min(serve)
    print(f"throwlab serve (empty database) answers after {s:.1f} s, throwlab demo after {d:.1f} s "
          f"(best of {args.runs}): demo / serve = {d / s:.1f}; target: the demo within 60 s "
          f"{'within' if d <= 60 else 'OVER'}")


if __name__ == "__main__":
    main()
