"""The store with real SQLite files: migrations from an empty database, the single writer, raw files, the lock."""

from __future__ import annotations

import sqlite3
import threading

import pytest

from throwlab.store.db import Database, connect
from throwlab.store.lock import ServerLock, ServerLockError
from throwlab.store.migrate import MIGRATIONS_DIR, applied_versions, available, migrate
from throwlab.store.raw import LocalRawStore, RawDataError, sha256_hex

TABLES = {"users", "auth_sessions", "api_tokens", "teams", "team_members", "athletes", "sensors",
          "sensor_calibrations", "sensor_setups", "sessions", "session_files", "throws", "throw_results", "flags",
          "jobs", "schema_migrations"}


def test_migrations_from_an_empty_database_create_the_schema(tmp_path):
    conn = connect(tmp_path / "t.db")
    assert migrate(conn) == [m.version for m in available()] == list(range(1, len(available()) + 1))
    names = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert TABLES <= names
    cols = {r[1] for r in conn.execute("PRAGMA table_info(throws)")}
    assert {"peak_elbow_varus_torque_nm", "peak_shoulder_ir_torque_nm", "peak_ir_velocity_dps",
            "peak_elbow_extension_dps", "peak_pronation_dps", "peak_elbow_force_n", "arm_slot_deg", "quality",
            "start_s", "end_s", "session_id", "athlete_id"} <= cols
    indexed = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'index' AND tbl_name = 'throws'")}
    assert {"throws_athlete_time", "throws_varus", "throws_ir_velocity"} <= indexed
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("PRAGMA foreign_keys").fetchone()[0] == 1
    assert migrate(conn) == []  # up to date: nothing applied twice
    assert applied_versions(conn) == [m.version for m in available()]


def test_a_new_migration_applies_on_top_and_a_failing_one_leaves_nothing(tmp_path):
    mig = tmp_path / "migrations"
    mig.mkdir()
    for m in available():
        (mig / f"{m.version:04d}_{m.name}.sql").write_text(m.sql)
    conn = connect(tmp_path / "t.db")
    migrate(conn, mig)
    n = len(available())
    (mig / f"{n + 1:04d}_add_note.sql").write_text("ALTER TABLE teams ADD COLUMN note TEXT NOT NULL DEFAULT '';")
    assert migrate(conn, mig) == [n + 1]
    assert "note" in {r[1] for r in conn.execute("PRAGMA table_info(teams)")}
    (mig / f"{n + 2:04d}_broken.sql").write_text("CREATE TABLE half_done (x INTEGER);\nALTER TABLE nope ADD x;")
    with pytest.raises(sqlite3.OperationalError):
        migrate(conn, mig)
    assert "half_done" not in {r[0] for r in conn.execute("SELECT name FROM sqlite_master")}
    assert applied_versions(conn)[-1] == n + 1


def test_migration_numbers_must_not_have_gaps_and_a_newer_database_is_refused(tmp_path):
    assert [m.version for m in available(MIGRATIONS_DIR)] == list(range(1, len(available()) + 1))
    gap = tmp_path / "gap"
    gap.mkdir()
    (gap / "0001_a.sql").write_text("SELECT 1;")
    (gap / "0003_c.sql").write_text("SELECT 1;")
    with pytest.raises(ValueError, match="without gaps"):
        available(gap)
    conn = connect(tmp_path / "t.db")
    migrate(conn)
    conn.execute("INSERT INTO schema_migrations VALUES (999, 'future', 'x')")
    with pytest.raises(RuntimeError, match="newer"):
        migrate(conn)


def test_the_single_writer_commits_or_rolls_back_and_readers_see_only_commits(tmp_path):
    conn = connect(tmp_path / "t.db")
    migrate(conn)
    conn.close()
    db = Database(tmp_path / "t.db")
    with db.write() as w:
        w.execute("INSERT INTO teams (name, created_at) VALUES ('a', 'x')")
    with pytest.raises(ZeroDivisionError):
        with db.write() as w:
            w.execute("INSERT INTO teams (name, created_at) VALUES ('b', 'x')")
            1 / 0
    inside = threading.Event()
    release = threading.Event()

    def slow_writer():
        with db.write() as w:
            w.execute("INSERT INTO teams (name, created_at) VALUES ('c', 'x')")
            inside.set()
            release.wait(5)

    t = threading.Thread(target=slow_writer)
    t.start()
    inside.wait(5)
    with db.read() as r:  # WAL: a reader is not blocked by the open write and does not see it
        assert [x[0] for x in r.execute("SELECT name FROM teams ORDER BY id")] == ["a"]
        with pytest.raises(sqlite3.OperationalError):  # readers are query_only
            r.execute("INSERT INTO teams (name, created_at) VALUES ('d', 'x')")
    release.set()
    t.join()
    with db.read() as r:
        assert [x[0] for x in r.execute("SELECT name FROM teams ORDER BY id")] == ["a", "c"]
    db.close()


def test_raw_store_is_content_addressed_verified_and_idempotent(tmp_path):
    raw = LocalRawStore(tmp_path / "raw")
    data = b"Time (s),Gyroscope X (deg/s)\n0.0,1.0\n"
    key = raw.put(data)
    assert key == sha256_hex(data) and raw.exists(key)
    assert raw.put(data) == key and raw.get(key) == data
    assert len([p for p in (tmp_path / "raw").rglob("*") if p.is_file()]) == 1
    path = next(p for p in (tmp_path / "raw").rglob("*") if p.is_file())
    path.write_bytes(data.replace(b"1.0", b"2.0"))
    with pytest.raises(RawDataError, match="checksum"):
        raw.get(key)
    raw.delete(key)
    with pytest.raises(RawDataError, match="missing"):
        raw.get(key)
    with pytest.raises(ValueError):
        raw.get("../../etc/passwd")
    assert raw.config.open().root == raw.root


def test_one_server_per_data_folder(tmp_path):
    first = ServerLock(tmp_path).acquire()
    with pytest.raises(ServerLockError, match="another throwlab server"):
        ServerLock(tmp_path).acquire()
    first.release()
    ServerLock(tmp_path).acquire().release()
