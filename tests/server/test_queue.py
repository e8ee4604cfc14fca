"""The SQLite job queue on a real file: claim, lease, heartbeat, progress, finish, fail, retry, requeue."""

from __future__ import annotations

import sqlite3
import time

import pytest

from throwlab.jobs.queue import JobStateError, SQLiteJobQueue
from throwlab.store.db import Database, connect
from throwlab.store.migrate import migrate


@pytest.fixture
def db(tmp_path):
    conn = connect(tmp_path / "q.db")
    migrate(conn)
    conn.close()
    d = Database(tmp_path / "q.db")
    with d.write() as w:
        w.execute("INSERT INTO teams (name, created_at) VALUES ('t', 'x')")
        w.execute("INSERT INTO athletes (team_id, name, handedness, body_mass_kg, body_json, created_at) "
                  "VALUES (1, 'a', 'right', 75, '{}', 'x')")
        for i in range(3):
            w.execute("INSERT INTO sessions (athlete_id, recorded_at, source, digest, status, created_at) "
                      "VALUES (1, 'x', 'test', ?, 'queued', 'x')", (f"d{i}",))
    yield d
    d.close()


def status(db, table, id_):
    with db.read() as r:
        return r.execute(f"SELECT status FROM {table} WHERE id = ?", (id_,)).fetchone()[0]


def test_lifecycle_claims_in_order_records_progress_and_finishes_atomically(db):
    q = SQLiteJobQueue(db)
    with db.write() as w:
        j1, j2 = q.enqueue(w, 1, None), q.enqueue(w, 2, None)
    assert status(db, "sessions", 1) == "queued"
    a = q.claim("A", 30)
    assert a.id == j1 and a.status == "running" and a.attempts == 1 and a.lease_owner == "A"
    assert status(db, "sessions", 1) == "analysing"
    assert q.progress(j1, "A", "throw 1 of 3", 0.4)
    assert not q.progress(j1, "B", "not mine", 0.9)
    got = q.get(j1)
    assert (got.stage, got.progress) == ("throw 1 of 3", 0.4)
    assert q.claim("A", 30).id == j2 and q.claim("A", 30) is None

    def store(tx):
        tx.execute("UPDATE sessions SET notes = 'stored' WHERE id = 1")

    assert q.finish(j1, "A", store)
    assert q.get(j1).status == "done" and q.get(j1).progress == 1.0
    assert status(db, "sessions", 1) == "analysed"
    with db.read() as r:
        assert r.execute("SELECT notes FROM sessions WHERE id = 1").fetchone()[0] == "stored"


def test_one_active_job_per_session(db):
    q = SQLiteJobQueue(db)
    with db.write() as w:
        q.enqueue(w, 1, None)
    with pytest.raises(sqlite3.IntegrityError):
        with db.write() as w:
            q.enqueue(w, 1, None)


def test_a_failing_store_rolls_back_and_the_job_stays_running(db):
    q = SQLiteJobQueue(db)
    with db.write() as w:
        j = q.enqueue(w, 1, None)
    q.claim("A", 30)

    def store(tx):
        tx.execute("UPDATE sessions SET notes = 'half' WHERE id = 1")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        q.finish(j, "A", store)
    assert q.get(j).status == "running"
    with db.read() as r:
        assert r.execute("SELECT notes FROM sessions WHERE id = 1").fetchone()[0] == ""


def test_expired_leases_are_requeued_and_the_old_owner_cannot_write(db):
    q = SQLiteJobQueue(db, max_attempts=2)
    with db.write() as w:
        j = q.enqueue(w, 1, None)
    q.claim("A", 0.01)
    time.sleep(0.05)
    assert q.requeue_expired() == [j]
    assert q.get(j).status == "queued" and "interrupted" in q.get(j).stage
    b = q.claim("B", 30)
    assert b.attempts == 2 and b.lease_owner == "B"
    assert not q.finish(j, "A", lambda tx: tx.execute("UPDATE sessions SET notes = 'stale' WHERE id = 1"))
    with db.read() as r:
        assert r.execute("SELECT notes FROM sessions WHERE id = 1").fetchone()[0] == ""
    q.heartbeat("B", [j], 0.01)
    time.sleep(0.05)
    assert q.requeue_expired() == [j]  # attempts exhausted: failed, not queued forever
    assert q.get(j).status == "failed" and "interrupted 2 times" in q.get(j).error
    assert status(db, "sessions", 1) == "failed"


def test_heartbeat_keeps_a_lease_alive(db):
    q = SQLiteJobQueue(db)
    with db.write() as w:
        j = q.enqueue(w, 1, None)
    q.claim("A", 0.2)
    for _ in range(4):
        time.sleep(0.1)
        q.heartbeat("A", [j], 0.2)
        assert q.requeue_expired() == []
    assert q.get(j).status == "running"


def test_orphans_of_a_dead_server_are_requeued_at_start(db):
    q = SQLiteJobQueue(db)
    with db.write() as w:
        j1, j2 = q.enqueue(w, 1, None), q.enqueue(w, 2, None)
    q.claim("dead-server", 3600)
    q.claim("me", 3600)
    assert q.requeue_orphans("me") == [j1]
    assert q.get(j1).status == "queued" and q.get(j2).status == "running"


def test_fail_retry_and_release(db):
    q = SQLiteJobQueue(db, max_attempts=3)
    with db.write() as w:
        j = q.enqueue(w, 1, None)
    q.claim("A", 30)
    assert q.fail(j, "A", "worker died", retryable=True) == "queued"
    q.claim("A", 30)
    assert q.fail(j, "A", "no alignment trial found") == "failed"
    assert q.get(j).error == "no alignment trial found" and q.get(j).finished_at
    with pytest.raises(JobStateError):
        q.retry(j + 100)
    again = q.retry(j)
    assert again.status == "queued" and again.attempts == 0 and again.error is None
    with pytest.raises(JobStateError, match="only a failed job"):
        q.retry(j)
    q.claim("A", 30)
    assert q.release("A") == [j]
    assert q.get(j).status == "queued" and q.get(j).attempts == 0
