"""The API fuzzing with a longer budget than the suite's (issue 12): prints its figures, asserts nothing.

    python bench/fuzz_api.py                  # both runs below: ~100 examples per operation, ~10 min
    python bench/fuzz_api.py --examples 30    # quicker

(a) tests/server/test_api_fuzz.py with ``THROWLAB_FUZZ_EXAMPLES`` examples per operation (the suite uses 10):
    hypothesis over each operation of the OpenAPI document, real ids of a seeded world in half the generated
    paths, queries and bodies, as a real coach on a real uvicorn server; checks: no 5xx, status codes,
    content types, headers and bodies as declared. Prints requests by status class and the failures.
(b) the schemathesis command line against a fresh seeded server, as the audit ran it: the examples,
    coverage (boundary values), fuzzing and stateful phases (``--max-examples``), the same checks plus
    ``negative_data_rejection`` (a request breaking the schema must get a 4xx), reported apart. Prints
    schemathesis' summary: test cases generated, failures by kind.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "backend"))


def run_suite_fuzz(examples: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "tally.json"
        env = {**os.environ, "THROWLAB_FUZZ_EXAMPLES": str(examples), "THROWLAB_FUZZ_REPORT": str(report)}
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                            "tests/server/test_api_fuzz.py"], cwd=ROOT, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        tally = json.loads(report.read_text()) if report.exists() else {}
    print(f"(a) hypothesis over the OpenAPI document, {examples} examples per operation: {wall:.0f} s")
    print(f"    requests {tally.get('requests', 0)}: " + ", ".join(f"{k} {tally[k]}" for k in sorted(tally)
                                                              if k != "requests"))
    print(f"    pytest: {p.stdout.strip().splitlines()[-1] if p.stdout.strip() else p.stderr[-500:]}")
    if p.returncode != 0:
        print(p.stdout[-6000:])


def run_cli_fuzz(examples: int, max_time_s: int) -> None:
    from tests.server.conftest import ADMIN_EMAIL, ADMIN_PASSWORD, Api, ServerProcess, bundle_files
    from tests.server.fuzz_support import CHECK_NAMES, EXCLUDED_PATH_REGEX, seed_world

    with tempfile.TemporaryDirectory() as tmp:
        srv = ServerProcess(Path(tmp) / "server", THROWLAB_MAX_UPLOAD_MB="8").start()
        try:
            admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
            world = seed_world(srv, admin, bundle_files(250.0, 1, 97))
            checks = ",".join((*CHECK_NAMES, "negative_data_rejection"))
            cmd = [str(Path(sys.executable).with_name("schemathesis")), "run", f"{srv.url}/openapi.json",
                   "-H", f"Authorization: {world['token']}", "--checks", checks,
                   # (not the live event stream; not DELETE /auth/tokens/{id}: it could revoke the token in use)
                   "--exclude-path-regex", f"({EXCLUDED_PATH_REGEX}|/auth/tokens/)",
                   "--max-examples", str(examples), "--max-time", str(max_time_s), "--request-timeout", "30",
                   "--phases", "examples,coverage,fuzzing,stateful", "--seed", "1", "-w", "2",
                   "--no-color"]
            t0 = time.perf_counter()
            p = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp)  # (its .schemathesis/ cache there)
            wall = time.perf_counter() - t0
        finally:
            srv.stop()
    out = p.stdout
    print(f"(b) schemathesis run (examples, coverage, fuzzing, stateful; max {examples} examples per operation, "
          f"{max_time_s} s at most): {wall:.0f} s, exit {p.returncode}")
    summary = out[out.find("=== SUMMARY"):] if "=== SUMMARY" in out else out[-3000:]
    print("    " + summary.replace("\n", "\n    "))
    failures = out[out.find("=== FAILURES"):out.find("=== WARNINGS")] if "=== FAILURES" in out else ""
    if failures:
        print(failures[:8000])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--examples", type=int, default=100, help="examples per operation (default 100)")
    ap.add_argument("--max-time", type=int, default=300, help="time budget of run (b), s (default 300)")
    ap.add_argument("--only", choices=("a", "b"), default=None, help="run only (a) or (b)")
    args = ap.parse_args()
    if args.only in (None, "a"):
        run_suite_fuzz(args.examples)
    if args.only in (None, "b"):
        run_cli_fuzz(args.examples, args.max_time)
    return 0


if __name__ == "__main__":
    sys.exit(main())
