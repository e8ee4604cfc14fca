"""Migration 0002 (live sessions) on a real SQLite file holding data written under 0001: the sessions table is
rebuilt (its CHECK gains 'live') keeping every row, id counter, index, trigger and foreign key. Migration 0003
(a remembered serial source) on data written under 0002."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import pytest

from throwlab.store.db import connect
from throwlab.store.migrate import MIGRATIONS_DIR, applied_versions, migrate


def _upto(tmp_path, version: int) -> Path:
    """A migrations folder holding the project's migrations 1..version."""
    only = tmp_path / f"m{version:04d}"
    only.mkdir(exist_ok=True)
    for p in sorted(MIGRATIONS_DIR.glob("*.sql"))[:version]:
        shutil.copy(p, only)
    return only


def _at_0001(tmp_path) -> sqlite3.Connection:
    conn = connect(tmp_path / "t.db")
    assert migrate(conn, _upto(tmp_path, 1)) == [1]
    return conn


def _fill(c: sqlite3.Connection) -> None:
    """A little of everything, as the server writes it: sessions in every status, files, throws with results,
    rule and manual flags, jobs, a setup; one session deleted (its id must never come back)."""
    x = "2024-05-01T10:00:00Z"
    c.execute("INSERT INTO users (email, name, role, password_hash, created_at) VALUES ('c@t', 'C', 'coach', 'h', ?)",
              (x,))
    c.execute("INSERT INTO teams (name, created_at) VALUES ('red', ?)", (x,))
    c.execute("INSERT INTO athletes (team_id, name, handedness, body_mass_kg, body_json, created_at) "
              "VALUES (1, 'A', 'right', 80, '{}', ?)", (x,))
    c.execute("INSERT INTO sensor_setups (athlete_id, date, created_at) VALUES (1, '2024-05-01', ?)", (x,))
    for i, status in enumerate(("queued", "analysing", "analysed", "failed", "analysed", "analysed")):
        c.execute("INSERT INTO sessions (athlete_id, setup_id, recorded_at, source, notes, digest, status, "
                  "uploaded_by, created_at) VALUES (1, ?, ?, 'upload:s.zip', ?, ?, ?, 1, ?)",
                  (1 if i % 2 else None, f"2024-05-0{i + 1}T10:00:00Z", f"note {i}", f"d{i}", status, x))
        sid = i + 1
        c.execute("INSERT INTO session_files (session_id, name, sha256, size) VALUES (?, 'upper_arm.csv', ?, 10)",
                  (sid, f"{i:064x}"))
        for k in range(2):
            cur = c.execute("INSERT INTO throws (session_id, athlete_id, recorded_at, idx, start_s, end_s, "
                            "peak_elbow_varus_torque_nm, quality, analysis_version) VALUES (?, 1, ?, ?, ?, ?, ?, "
                            "'ok', 'v1')", (sid, f"2024-05-0{i + 1}T10:00:00Z", k, 10.0 * k, 10.0 * k + 2,
                                            50.0 + i + k))
            c.execute("INSERT INTO throw_results (throw_id, result) VALUES (?, ?)", (cur.lastrowid, b"z"))
            c.execute("INSERT INTO flags (throw_id, session_id, athlete_id, source, rule, reason, created_at) "
                      "VALUES (?, ?, 1, ?, ?, 'r', ?)", (cur.lastrowid, sid, "rule" if k else "manual",
                                                         "varus_limit" if k else None, x))
    c.execute("INSERT INTO jobs (session_id, status, created_at, updated_at) VALUES (3, 'done', ?, ?)", (x, x))
    c.execute("INSERT INTO jobs (session_id, status, error, created_at, updated_at) VALUES (4, 'failed', 'e', ?, ?)",
              (x, x))
    c.execute("DELETE FROM sessions WHERE id = 6")  # the newest: AUTOINCREMENT must not reuse 6


def _dump(c: sqlite3.Connection) -> dict:
    tables = [r[0] for r in c.execute("SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT IN "
                                      "('schema_migrations', 'live_streams') ORDER BY name")]
    order = lambda t: "name" if t == "sqlite_sequence" else "rowid"  # noqa: E731  # the counters, by table
    return {t: [tuple(r) for r in c.execute(f"SELECT * FROM {t} ORDER BY {order(t)}")] for t in tables}


def _schema(c: sqlite3.Connection, kind: str) -> set[str]:
    return {r[0] for r in c.execute("SELECT name FROM sqlite_master WHERE type = ?", (kind,))}


def test_0002_rebuilds_sessions_keeping_rows_ids_indexes_triggers_and_foreign_keys(tmp_path):
    c = _at_0001(tmp_path)
    _fill(c)
    before = _dump(c)
    indexes, triggers = _schema(c, "index"), _schema(c, "trigger")
    with pytest.raises(sqlite3.IntegrityError):  # 0001 refuses a live session
        c.execute("INSERT INTO sessions (athlete_id, recorded_at, source, digest, status, created_at) VALUES "
                  "(1, 'x', 'live', 'l', 'live', 'x')")

    assert migrate(c, _upto(tmp_path, 2)) == [2]
    assert applied_versions(c) == [1, 2]
    assert _dump(c) == before  # every row of every table, ids included
    assert indexes <= _schema(c, "index") and {"sessions_athlete_time", "sessions_time"} <= _schema(c, "index")
    assert triggers | {"jobs_not_while_live"} == _schema(c, "trigger")
    assert c.execute("PRAGMA foreign_keys").fetchone()[0] == 1
    assert c.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert c.execute("PRAGMA foreign_key_check").fetchall() == []
    assert "status IN ('live', " in c.execute("SELECT sql FROM sqlite_master WHERE name = 'sessions'").fetchone()[0]
    assert not [r for r in c.execute("SELECT sql FROM sqlite_master WHERE sql LIKE '%new_sessions%'")]

    # ids go on after the deleted one; the unique digest per athlete still holds
    cur = c.execute("INSERT INTO sessions (athlete_id, recorded_at, source, digest, status, created_at) VALUES "
                    "(1, 'x', 'live', 'live:1', 'live', 'x')")
    assert cur.lastrowid == 7
    with pytest.raises(sqlite3.IntegrityError):
        c.execute("INSERT INTO sessions (athlete_id, recorded_at, source, digest, status, created_at) VALUES "
                  "(1, 'x', 'upload', 'd0', 'queued', 'x')")
    # the jobs triggers drive the rebuilt table's status
    job = c.execute("INSERT INTO jobs (session_id, status, created_at, updated_at) VALUES (1, 'queued', 'x', 'x')")
    c.execute("UPDATE jobs SET status = 'running' WHERE id = ?", (job.lastrowid,))
    assert c.execute("SELECT status FROM sessions WHERE id = 1").fetchone()[0] == "analysing"
    # no job while a live stream is open; once it has ended, the job moves the status on
    c.execute("INSERT INTO live_streams (session_id, path, created_at) VALUES (7, 'live/7.txt', 'x')")
    with pytest.raises(sqlite3.IntegrityError, match="live"):
        c.execute("INSERT INTO jobs (session_id, status, created_at, updated_at) VALUES (7, 'queued', 'x', 'x')")
    c.execute("UPDATE live_streams SET ended_at = 'y' WHERE session_id = 7")
    c.execute("INSERT INTO jobs (session_id, status, created_at, updated_at) VALUES (7, 'queued', 'x', 'x')")
    assert c.execute("SELECT status FROM sessions WHERE id = 7").fetchone()[0] == "queued"

    # foreign keys into and out of the rebuilt table still act
    with pytest.raises(sqlite3.IntegrityError):
        c.execute("INSERT INTO throws (session_id, athlete_id, recorded_at, idx, start_s, end_s, quality, "
                  "analysis_version) VALUES (99, 1, 'x', 0, 0, 1, 'ok', 'v')")
    with pytest.raises(sqlite3.IntegrityError):
        c.execute("UPDATE sessions SET athlete_id = 42 WHERE id = 1")
    c.execute("DELETE FROM sensor_setups WHERE id = 1")  # ON DELETE SET NULL
    assert c.execute("SELECT count(*) FROM sessions WHERE setup_id IS NOT NULL").fetchone()[0] == 0
    c.execute("DELETE FROM sessions WHERE id = 3")  # cascades: files, throws, results, flags, jobs
    for table in ("session_files", "throws", "flags", "jobs"):
        assert c.execute(f"SELECT count(*) FROM {table} WHERE session_id = 3").fetchone()[0] == 0, table
    assert c.execute("SELECT count(*) FROM throw_results").fetchone()[0] == 8
    c.execute("DELETE FROM sessions WHERE id = 7")
    assert c.execute("SELECT count(*) FROM live_streams").fetchone()[0] == 0


def test_0002_refuses_a_database_whose_rows_break_a_foreign_key_and_changes_nothing(tmp_path):
    c = _at_0001(tmp_path)
    _fill(c)
    c.execute("PRAGMA foreign_keys = OFF")  # a damaged database: a throw of a session that is gone
    c.execute("INSERT INTO throws (session_id, athlete_id, recorded_at, idx, start_s, end_s, quality, "
              "analysis_version) VALUES (77, 1, 'x', 0, 0, 1, 'ok', 'v')")
    c.execute("PRAGMA foreign_keys = ON")
    before = _dump(c)
    with pytest.raises(RuntimeError, match="foreign key"):
        migrate(c, _upto(tmp_path, 2))
    assert applied_versions(c) == [1]
    assert _dump(c) == before
    assert "live_streams" not in _schema(c, "table")
    assert "status IN ('queued', " in c.execute("SELECT sql FROM sqlite_master WHERE name = 'sessions'").fetchone()[0]
    assert c.execute("PRAGMA foreign_keys").fetchone()[0] == 1


def test_0003_adds_the_remembered_serial_source_to_open_streams(tmp_path):
    c = _at_0001(tmp_path)
    _fill(c)
    migrate(c, _upto(tmp_path, 2))
    c.execute("INSERT INTO sessions (athlete_id, recorded_at, source, digest, status, created_at) VALUES "
              "(1, 'x', 'live', 'live:1', 'live', 'x')")
    c.execute("INSERT INTO live_streams (session_id, path, created_at) VALUES (7, 'live/7.txt', 'x')")
    before = _dump(c)
    assert migrate(c, _upto(tmp_path, 3)) == [3]
    assert _dump(c)["sessions"] == before["sessions"]
    assert [tuple(r) for r in c.execute("SELECT serial_port, serial_baudrate FROM live_streams")] == [(None, None)]
    c.execute("UPDATE live_streams SET serial_port = '/dev/ttyUSB0', serial_baudrate = 115200")
    with pytest.raises(sqlite3.IntegrityError):
        c.execute("UPDATE live_streams SET serial_baudrate = 0")
    assert c.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
