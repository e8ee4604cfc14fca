"""Demo data: a fresh database seeded from the simulator (``throwlab demo``).

One team ("Demo Throwers") with two coaches, one staff member and four players (player4 left-handed), each
player with about three weeks of sessions (two a week, 2–4 throws each, simulated at 250 Hz), a sensor pair and
a setup per session day; the team's flag rules raise a few flags, and the staff member adds one by hand.

Sessions go through the same code as uploads and jobs: :func:`throwlab.jobs.worker.check_upload` and
:func:`throwlab.jobs.worker.run_analysis` (in a process pool), then the queue (enqueue → claim → finish) and
:func:`throwlab.services.results.store_analysis`, in recording order so each athlete's baseline builds up.
"""

from __future__ import annotations

import os
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from datetime import date, datetime, time, timedelta, timezone
from pathlib import Path
from typing import Callable

from throwlab.settings import ServerSettings

TEAM = "Demo Throwers"
FS_HZ = 250.0
WEEKS = 3
#: (email, name, role); players also get an athlete of the same name.
USERS = (
    ("admin@demo", "Demo Admin", "admin"),
    ("coach1@demo", "Casey Coach", "coach"),
    ("coach2@demo", "Robin Coach", "coach"),
    ("staff1@demo", "Sam Trainer", "staff"),
    ("player1@demo", "Alex Ace", "player"),
    ("player2@demo", "Blake Bullpen", "player"),
    ("player3@demo", "Cory Closer", "player"),
    ("player4@demo", "Drew Southpaw", "player"),
)
LEFT_HANDED = {"player4@demo"}
#: The demo's players throw a baseball (held until release, in the simulation and in the analysis).
DEMO_BALL_KG = 0.145
#: Rules of the demo team: an absolute limit the hardest simulated throws exceed, and a baseline rule.
DEMO_RULES = {"varus_limit_nm": 72.0, "varus_baseline_pct": 30.0, "baseline_min_throws": 8, "baseline_window": 30}
IDENTITY_CALIBRATION = {"gyroscope": {"offset_dps": [0.0, 0.0, 0.0],
                                      "matrix": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}}


@dataclass(frozen=True)
class DemoSummary:
    users: tuple[tuple[str, str], ...]   # (email, role)
    password: str
    sessions: int
    throws: int
    flags: int


def session_plan(today: date, n_players: int) -> list[tuple[int, datetime, int, int]]:
    """(player index, recorded_at, n_throws, seed) for every demo session: Mondays and Thursdays of the last
    ``WEEKS`` weeks up to today (so the roster's "last 7 days" has throws), late afternoon UTC, players 20
    minutes apart."""
    monday = today - timedelta(days=today.weekday()) - timedelta(weeks=WEEKS - 1)
    plan = []
    for week in range(WEEKS):
        for day in (0, 3):
            d = monday + timedelta(weeks=week, days=day)
            if d > today:
                continue
            for p in range(n_players):
                seed = 1000 + 97 * p + 10 * week + day
                n = 2 + (seed * 7 + p) % 3
                when = datetime.combine(d, time(16, 0), timezone.utc) + timedelta(minutes=20 * p)
                plan.append((p, when, n, seed))
    return plan


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _simulate_and_analyse(task: tuple[int, int, str, str]):
    """In a pool process: simulate one session, check it like an upload, analyse it."""
    n_throws, seed, handedness, raw_root = task
    from throwlab.formats.bundle import write_bundle
    from throwlab.jobs import worker
    from throwlab.motion.simulate import SimulationSettings, simulate_session
    from throwlab.store.raw import RawStoreConfig

    sim = simulate_session(SimulationSettings(fs_hz=FS_HZ, n_throws=n_throws, seed=seed, handedness=handedness,
                                              ball_mass_kg=DEMO_BALL_KG))
    with tempfile.TemporaryDirectory() as tmp:
        write_bundle(tmp, sim.recording, sim.athlete, ball_mass_kg=DEMO_BALL_KG)
        files = {p.name: p.read_bytes() for p in Path(tmp).iterdir()}
    raw = RawStoreConfig("local", raw_root)
    check = worker.check_upload(None, files, f"demo-{seed}", raw_config=raw)
    out = worker.run_analysis(None, {n: s for n, s, _ in check.files}, None, check.parsed, raw_config=raw)
    return check.files, check.digest, check.athlete_json, out


def seed_demo(settings: ServerSettings, password: str, progress: Callable[[str], None] = print,
              today: date | None = None, processes: int | None = None) -> DemoSummary:
    """Create and fill a demo database at ``settings.db`` (which must not exist yet)."""
    from throwlab.jobs.queue import SQLiteJobQueue
    from throwlab.services import athletes, flags, results, sensors, teams, users
    from throwlab.services.scope import Scope
    from throwlab.store.db import Database, connect, to_utc_iso, utc_now_iso
    from throwlab.store.migrate import migrate
    from throwlab.store.raw import LocalRawStore

    s = settings.prepare()
    if s.db.exists():
        raise FileExistsError(f"{s.db} exists; the demo starts from a fresh database")
    conn = connect(s.db)
    migrate(conn)
    conn.close()
    db = Database(s.db)
    raw = LocalRawStore(s.data_path / "raw")
    queue = SQLiteJobQueue(db)
    try:
        made = {}
        with db.write() as w:
            for email, name, role in USERS:
                made[email] = users.create_user_unchecked(w, email, name, role, password)
            team = teams.create_team_unchecked(w, TEAM, DEMO_RULES)
            for email, _, role in USERS:
                if role in ("coach", "staff"):
                    teams.add_member_unchecked(w, team["id"], made[email].id)
        players = [e for e, _, r in USERS if r == "player"]
        plan = session_plan(today or datetime.now(timezone.utc).date(), len(players))
        hand = ["left" if e in LEFT_HANDED else "right" for e in players]
        progress(f"simulating and analysing {len(plan)} sessions at {FS_HZ:g} Hz …")
        tasks = [(n, seed, hand[p], str(raw.root)) for p, _, n, seed in plan]
        n_proc = processes or max(1, min(4, os.cpu_count() or 1))
        done = []
        with ProcessPoolExecutor(n_proc, initializer=_ignore_sigint) as pool:
            for i, res in enumerate(pool.map(_simulate_and_analyse, tasks), start=1):
                done.append(res)
                if i % 4 == 0 or i == len(plan):
                    progress(f"  {i}/{len(plan)} sessions")

        admin = Scope(made["admin@demo"])
        athlete_ids: dict[int, int] = {}
        sensor_pairs: dict[int, tuple[int, int]] = {}
        with db.write() as w:
            for p, email in enumerate(players):
                first = next(r for (pp, *_), r in zip(plan, done) if pp == p)
                body = first[2]
                a = athletes.create_athlete_unchecked(w, team["id"], made[email].name, body, made[email].id)
                athlete_ids[p] = a["id"]
                pair = []
                for seg in ("UA", "FA"):
                    sensor = sensors.create_sensor(w, admin, team["id"], f"XIO-{p + 1}{seg}-{4100 + p}", "x-io NGIMU")
                    sensors.add_calibration(w, admin, sensor["id"], IDENTITY_CALIBRATION)
                    pair.append(sensor["id"])
                sensor_pairs[p] = (pair[0], pair[1])

        n_throws = 0
        order = sorted(range(len(plan)), key=lambda i: plan[i][1])
        for i in order:
            p, when, _, seed = plan[i]
            files, digest, _, out = done[i]
            with db.write() as w:
                setup = sensors.create_setup(w, admin, athlete_ids[p], when.date(), *sensor_pairs[p],
                                             {"upper_arm": "lateral, mid upper arm", "forearm": "dorsal, distal"})
                cur = w.execute("INSERT INTO sessions (athlete_id, setup_id, recorded_at, source, notes, digest, "
                                "status, uploaded_by, created_at) VALUES (?, ?, ?, 'demo', ?, ?, 'queued', ?, ?)",
                                (athlete_ids[p], setup["id"], to_utc_iso(when), f"simulated (seed {seed})", digest,
                                 made[players[p]].id, utc_now_iso()))
                sid = cur.lastrowid
                w.execute("INSERT INTO session_files (session_id, name, sha256, size) VALUES "
                          + ", ".join("(?, ?, ?, ?)" for _ in files), [v for f in files for v in (sid, *f)])
                queue.enqueue(w, sid, made[players[p]].id)
            job = queue.claim("demo-seeding", 60.0)
            queue.finish(job.id, "demo-seeding", lambda tx, sid=sid, out=out: results.store_analysis(tx, sid, out))
            n_throws += len(out.throws)

        staff = Scope(made["staff1@demo"])
        with db.write() as w:
            th = w.execute("SELECT id FROM throws WHERE athlete_id = ? ORDER BY recorded_at DESC, idx LIMIT 1",
                           (athlete_ids[1],)).fetchone()
            flags.create_flag(w, staff, th["id"], "said the elbow felt tight after this one; check next session")
            n_flags = w.execute("SELECT count(*) FROM flags").fetchone()[0]
        progress(f"seeded {len(plan)} sessions, {n_throws} throws, {n_flags} flags")
        return DemoSummary(users=tuple((e, r) for e, _, r in USERS), password=password, sessions=len(plan),
                           throws=n_throws, flags=n_flags)
    finally:
        db.close()


def describe(summary: DemoSummary, url: str) -> str:
    """What ``throwlab demo`` prints: the URL and the logins."""
    width = max(len(e) for e, _ in summary.users)
    lines = [f"throwlab demo: {url}   (API docs: {url}/docs)", "",
             f"  {'login'.ljust(width)}  role     password"]
    for email, role in summary.users:
        lines.append(f"  {email.ljust(width)}  {role:<7}  {summary.password}")
    lines += ["", f"  {summary.sessions} sessions, {summary.throws} throws, {summary.flags} flags; "
                  f"Ctrl+C stops the server"]
    return "\n".join(lines)

