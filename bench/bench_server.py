"""The server's two timings, through a real uvicorn on loopback and a real SQLite file (nothing asserted).

    python bench/bench_server.py             # full run: 5 uploads, 10 000 stored throws, 30 queries each
    python bench/bench_server.py --quick     # 2 uploads, 3 000 throws, 10 queries

(a) Upload → all throws listed, for a 60 s, 1 kHz, 3-throw session (the simulator's 3-throw session, ≈46 s,
    padded to 60 s with its own final still period): from starting the multipart POST of the .zip until
    ``GET /throws?session_id=…`` lists all three, polling the job every 10 ms. Target ≤ 1 s. Baseline: the
    same bundle analysed in this process (``load_bundle`` → ``analyze_session`` → ``session_to_dict``) — what
    ``throwlab analyze --json`` does; the ratio shows what the server adds (upload, checking, queue, storage).
(b) ``GET /throws`` over 10 000 stored throws (seeded straight into the database before the server starts:
    40 athletes in 2 teams, 5 % flagged), as a coach who sees one team: four typical queries (newest first;
    a varus threshold sorted by varus; open flags; one athlete and a date range), each returning a 50-item
    page with its total. Target ≤ 200 ms. Baseline: ``GET /api/v1/health`` (the HTTP round trip alone).

Best and median of the repeats are printed; the server runs with its default settings (workers = CPUs − 1).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "backend"))

import numpy as np  # noqa: E402

API = "/api/v1"
ADMIN = ("admin@bench", "bench-admin-password")
COACH = ("coach@bench", "bench-coach-password")
TARGET_UPLOAD_S = 1.0
TARGET_LIST_S = 0.200


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def padded_session(fs_hz: float, n_throws: int, seconds: float):
    """The simulator's session, its final still period repeated until it lasts ``seconds``."""
    from throwlab.motion.recording import ArmRecording, ImuRecording
    from throwlab.motion.simulate import SimulationSettings, simulate_session

    sim = simulate_session(SimulationSettings(fs_hz=fs_hz, n_throws=n_throws, seed=0))
    rec = sim.recording
    n = rec.upper_arm.n_samples
    extra = int(round(seconds * fs_hz)) - n
    if extra <= 0:
        return sim.recording, sim.athlete
    block = int(fs_hz)  # the last second: still
    reps = -(-extra // block)

    def pad(imu: ImuRecording) -> ImuRecording:
        dt = 1.0 / fs_hz
        t = np.concatenate([imu.t_s, imu.t_s[-1] + dt * np.arange(1, reps * block + 1)])[:n + extra]
        tile = lambda a: None if a is None else np.concatenate([a, np.tile(a[-block:], (reps, 1))])[:n + extra]  # noqa: E731
        return ImuRecording(np.round(t, 7), tile(imu.gyr_rps), tile(imu.acc_mps2), tile(imu.mag_ut))

    return ArmRecording(pad(rec.upper_arm), pad(rec.forearm)), sim.athlete


def bundle_zip(recording, athlete, tag: str) -> bytes:
    from throwlab.formats.bundle import write_bundle

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "session.zip"
        write_bundle(path, recording, athlete, extra_files={"run.txt": tag})
        return path.read_bytes()


def direct_analysis_s(zip_bytes: bytes, repeats: int) -> tuple[float, int]:
    from dataclasses import replace

    from throwlab.formats.bundle import load_bundle
    from throwlab.formats.results_json import session_to_dict
    from throwlab.motion.pipeline import AnalysisSettings, analyze_session

    best, n = float("inf"), 0
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "s.zip"
        p.write_bytes(zip_bytes)
        for _ in range(repeats):
            t0 = time.perf_counter()
            b = load_bundle(p)
            res = analyze_session(b.recording, b.athlete, replace(AnalysisSettings(), ball_mass_kg=b.ball_mass_kg))
            doc = session_to_dict(res)
            best = min(best, time.perf_counter() - t0)
            n = len(doc["throws"])
    return best, n


def seed_throws(db_path: Path, n_throws: int) -> None:
    """Teams, 40 athletes, sessions of 3 throws each and 5 % open flags, straight into a new database."""
    from throwlab.services import athletes, teams, users
    from throwlab.store.db import Database, connect
    from throwlab.store.migrate import migrate

    conn = connect(db_path)
    migrate(conn)
    conn.close()
    db = Database(db_path)
    rng = random.Random(0)
    blob = zlib.compress(json.dumps({"index": 0, "note": "synthetic"}).encode())
    with db.write() as w:
        users.create_user_unchecked(w, ADMIN[0], "Bench admin", "admin", ADMIN[1])
        coach = users.create_user_unchecked(w, COACH[0], "Bench coach", "coach", COACH[1])
        team_ids = [teams.create_team_unchecked(w, f"Team {i}", {})["id"] for i in (1, 2)]
        teams.add_member_unchecked(w, team_ids[0], coach.id)
        aids = [athletes.create_athlete_unchecked(w, team_ids[i % 2], f"Athlete {i}", {})["id"] for i in range(40)]
        t0 = time.time() - 365 * 86400
        n_sessions = -(-n_throws // 3)
        for s in range(n_sessions):
            aid = aids[s % len(aids)]
            when = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t0 + s * (365 * 86400 / n_sessions)))
            sid = w.execute("INSERT INTO sessions (athlete_id, recorded_at, source, digest, status, created_at) "
                            "VALUES (?, ?, 'bench', ?, 'analysed', ?)", (aid, when, f"d{s}", when)).lastrowid
            for i in range(min(3, n_throws - 3 * s)):
                varus = rng.gauss(50, 8)
                tid = w.execute(
                    "INSERT INTO throws (session_id, athlete_id, recorded_at, idx, start_s, end_s, release_s, "
                    "peak_elbow_varus_torque_nm, peak_shoulder_ir_torque_nm, peak_ir_velocity_dps, "
                    "peak_elbow_extension_dps, peak_pronation_dps, peak_elbow_force_n, peak_forearm_speed_dps, "
                    "arm_slot_deg, quality, analysis_version) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, "
                    "?, 'bench')",
                    (sid, aid, when, i, 20.0 + 9 * i, 23.0 + 9 * i, 21.5 + 9 * i, varus, varus * 0.85,
                     rng.gauss(3000, 300), rng.gauss(2300, 200), rng.gauss(1800, 200), rng.gauss(480, 50),
                     rng.gauss(3700, 300), rng.gauss(35, 8), "ok" if rng.random() > 0.1 else "warn")).lastrowid
                w.execute("INSERT INTO throw_results (throw_id, result) VALUES (?, ?)", (tid, blob))
                if rng.random() < 0.05:
                    w.execute("INSERT INTO flags (throw_id, session_id, athlete_id, source, rule, reason, created_at) "
                              "VALUES (?, ?, ?, 'rule', 'varus_limit', 'bench', ?)", (tid, sid, aid, when))
    db.close()


class Server:
    def __init__(self, root: Path) -> None:
        self.root = root
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {**os.environ, "THROWLAB_DB": str(root / "bench.db"), "THROWLAB_MAX_UPLOAD_MB": "500"}
        self.log = open(root / "server.log", "wb")
        self.proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "--factory",
                                      "throwlab.api.main:create_app_from_env", "--host", "127.0.0.1", "--port",
                                      str(self.port), "--log-level", "warning"], env=env, stdout=self.log,
                                     stderr=subprocess.STDOUT, cwd=HERE.parent)

    def wait(self, client) -> float:
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 120:
            if self.proc.poll() is not None:
                raise SystemExit(f"the server exited: {(self.root / 'server.log').read_text()}")
            try:
                if client.get(f"{self.url}{API}/health").status_code == 200:
                    return time.perf_counter() - t0
            except Exception:
                pass
            time.sleep(0.05)
        raise SystemExit("the server did not start")

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(timeout=30)
        self.log.close()


def login(client, url: str, who: tuple[str, str]) -> dict:
    r = client.post(f"{url}{API}/auth/login", json={"email": who[0], "password": who[1]})
    r.raise_for_status()
    tok = client.post(f"{url}{API}/auth/tokens", json={"name": "bench"},
                      headers={"X-CSRF-Token": r.json()["csrf_token"]}).json()["token"]
    client.cookies.clear()
    return {"Authorization": f"Bearer {tok}"}


def time_upload(client, url: str, headers: dict, athlete_id: int, data: bytes) -> dict:
    t0 = time.perf_counter()
    r = client.post(f"{url}{API}/sessions", headers=headers, data={"athlete_id": str(athlete_id)},
                    files={"bundle": ("session.zip", data, "application/zip")})
    r.raise_for_status()
    t_accepted = time.perf_counter() - t0
    up = r.json()
    while True:
        j = client.get(f"{url}{API}/jobs/{up['job']['id']}", headers=headers).json()
        if j["status"] in ("done", "failed"):
            break
        time.sleep(0.01)
    t_done = time.perf_counter() - t0
    listed = client.get(f"{url}{API}/throws", headers=headers, params={"session_id": up["session"]["id"]}).json()
    t_listed = time.perf_counter() - t0
    return {"accepted": t_accepted, "done": t_done, "listed": t_listed, "n": listed["total"], "status": j["status"]}


def main() -> None:
    import httpx

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and throws (smoke run)")
    ap.add_argument("--throws", type=int, default=None, help="stored throws for (b) (default 10000)")
    ap.add_argument("--uploads", type=int, default=None, help="uploads timed in (a) (default 5)")
    ap.add_argument("--queries", type=int, default=None, help="repeats of each query in (b) (default 30)")
    args = ap.parse_args()
    n_throws = args.throws or (3000 if args.quick else 10_000)
    n_uploads = args.uploads or (2 if args.quick else 5)
    n_queries = args.queries or (10 if args.quick else 30)

    print(f"throwlab server bench — {os.cpu_count()} CPUs, Python {sys.version.split()[0]}")
    with tempfile.TemporaryDirectory(prefix="throwlab-bench-") as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        seed_throws(root / "bench.db", n_throws)
        print(f"seeded {n_throws:,d} throws in {time.perf_counter() - t0:.1f} s")
        recording, athlete = padded_session(1000.0, 3, 60.0)
        zips = [bundle_zip(recording, athlete, f"run {i}") for i in range(n_uploads)]
        base_s, n_direct = direct_analysis_s(zips[0], 3)
        dur = recording.upper_arm.t_s[-1] - recording.upper_arm.t_s[0]
        print(f"session: {dur:.1f} s at 1000 Hz, {recording.upper_arm.n_samples:,d} samples per IMU, "
              f"zip {len(zips[0]) / 2**20:.1f} MB; analysed in this process: {n_direct} throws")

        server = Server(root)
        with httpx.Client(timeout=120) as client:
            started = server.wait(client)
            print(f"server up in {started:.1f} s ({server.url})")
            try:
                admin = login(client, server.url, ADMIN)
                team = client.get(f"{server.url}{API}/teams", headers=admin).json()["items"][0]["id"]
                aid = client.post(f"{server.url}{API}/athletes", headers=admin,
                                  json={"team_id": team, "name": "Bench upload"}).json()["id"]
                runs = [time_upload(client, server.url, admin, aid, z) for z in zips]
                coach = login(client, server.url, COACH)
                queries = {
                    "newest first": {},
                    "varus ≥ 60, by varus": {"min_peak_elbow_varus_torque_nm": 60,
                                             "sort": "-peak_elbow_varus_torque_nm"},
                    "open flags": {"flagged": "true"},
                    "athlete + date range": {"athlete_id": 1, "date_from": "2000-01-01", "date_to": "2100-01-01",
                                             "sort": "-peak_ir_velocity_dps"},
                }
                health = []
                for _ in range(n_queries):
                    t = time.perf_counter()
                    client.get(f"{server.url}{API}/health")
                    health.append(time.perf_counter() - t)
                timings = {}
                for name, params in queries.items():
                    ts = []
                    for _ in range(n_queries):
                        t = time.perf_counter()
                        r = client.get(f"{server.url}{API}/throws", headers=coach, params={**params, "limit": 50})
                        r.raise_for_status()
                        ts.append(time.perf_counter() - t)
                    timings[name] = (ts, r.json()["total"], len(r.json()["items"]))
            finally:
                server.stop()

    print()
    print("(a) upload → all throws listed (60 s, 1 kHz, 3 throws)")
    for i, r in enumerate(runs):
        print(f"    run {i + 1}: accepted {r['accepted'] * 1000:6.0f} ms, job done {r['done'] * 1000:6.0f} ms, "
              f"listed {r['listed'] * 1000:6.0f} ms ({r['n']} throws, job {r['status']})")
    best = min(r["listed"] for r in runs)
    med = statistics.median(r["listed"] for r in runs)
    print(f"    best {best * 1000:.0f} ms, median {med * 1000:.0f} ms   target ≤ {TARGET_UPLOAD_S * 1000:.0f} ms   "
          f"{'OK' if best <= TARGET_UPLOAD_S else 'OVER'}")
    print(f"    baseline (load + analyse + contract in-process): {base_s * 1000:.0f} ms → server / baseline = "
          f"{best / base_s:.2f}")
    print()
    print(f"(b) GET /throws over {n_throws:,d} stored throws, as a coach of one team (50 per page + total)")
    hb = min(health)
    for name, (ts, total, n) in timings.items():
        b, m = min(ts), statistics.median(ts)
        print(f"    {name:<24} best {b * 1000:6.1f} ms, median {m * 1000:6.1f} ms  ({n} of {total:,d})  "
              f"target ≤ {TARGET_LIST_S * 1000:.0f} ms {'OK' if m <= TARGET_LIST_S else 'OVER'}  "
              f"÷ health {m / hb:.1f}")
    print(f"    baseline GET /health: best {hb * 1000:.1f} ms, median {statistics.median(health) * 1000:.1f} ms")


if __name__ == "__main__":
    main()
