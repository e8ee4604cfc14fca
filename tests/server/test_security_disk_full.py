"""Security audit (issue 12, item 7): a full disk.

An upload that hit ENOSPC answered a bare 500 and left the files written so far; results that could not be
stored left their job ``running`` until its lease expired, because recording the failure failed too ("Task
exception was never retrieved"). Now:

- an upload whose files cannot be written, or whose database transaction cannot be, answers **507** naming
  the upload, and keeps nothing (no session, no job, no raw file, no staging folder);
- a job whose results cannot be stored is failed at once with an error that says the disk is full, even when
  the next writes fail too (the runner gives back its disk reserve and tries again), and can be retried once
  there is room (a retry or re-analysis that meets the full disk answers 507); the server stays usable;
- a ``COMMIT`` that fails leaves the database's single writer usable (it used to stay inside the failed
  transaction, so every later write failed).

The disk is filled by injection, in the real server processes through real HTTP: a ``sitecustomize`` on their
PYTHONPATH makes the raw store's file writes fail with ENOSPC for content carrying a marker, and SQLite
writes fail with ``SQLITE_FULL`` ("database or disk is full") for sessions whose notes ask for it.
"""

from __future__ import annotations

import asyncio
import errno
import os
import sqlite3
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI, File, UploadFile

from throwlab.store.db import Database, DiskReserve, connect, is_disk_full
from throwlab.store.migrate import migrate

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, Api, ServerProcess, make_users, raw_file_count, zip_bytes

#: A file with this in its bytes cannot be written: the disk filled up while the upload was being stored.
RAW_MARKER = b"FILL-THE-DISK"
NOTES_DB_FULL = "db-full-at-upload"
NOTES_RESULTS_FULL = "db-full-while-storing-results"

FULL_DISK = '''
import contextlib
import errno
import os
import sqlite3
import threading

from throwlab.services import results as _results
from throwlab.store import db as _db
from throwlab.store import raw as _raw
from throwlab.jobs import queue as _queue

RAW_MARKER = %(raw_marker)r
_lock = threading.Lock()
_state = {"writes_failing": 0, "results_failed": set()}


def _sqlite_full():
    exc = sqlite3.OperationalError("database or disk is full")
    exc.sqlite_errorcode, exc.sqlite_errorname = 13, "SQLITE_FULL"
    return exc


class _File:
    """A file on a disk that fills up before content with the marker is written."""

    def __init__(self, f):
        self._f = f

    def write(self, data):
        if RAW_MARKER in bytes(data):
            raise OSError(errno.ENOSPC, "No space left on device")
        return self._f.write(data)

    def __getattr__(self, name):
        return getattr(self._f, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return self._f.__exit__(*exc)


class _Os:
    def __getattr__(self, name):
        return getattr(os, name)

    def fdopen(self, fd, *args, **kwargs):
        return _File(os.fdopen(fd, *args, **kwargs))


_raw.os = _Os()

_enqueue = _queue.SQLiteJobQueue.enqueue


def enqueue(self, tx, session_id, *args, **kwargs):
    row = tx.execute("SELECT notes FROM sessions WHERE id = ?", (session_id,)).fetchone()
    if row is not None and row[0] == %(db_full)r:
        raise _sqlite_full()
    return _enqueue(self, tx, session_id, *args, **kwargs)


_queue.SQLiteJobQueue.enqueue = enqueue

_store_analysis = _results.store_analysis


def store_analysis(tx, session_id, out):
    row = tx.execute("SELECT notes FROM sessions WHERE id = ?", (session_id,)).fetchone()
    with _lock:
        first = row is not None and row[0] == %(results_full)r and session_id not in _state["results_failed"]
        if first:  # the results do not fit; neither do the next two writes, whatever they are
            _state["results_failed"].add(session_id)
            _state["writes_failing"] = 2
    if first:
        raise _sqlite_full()
    return _store_analysis(tx, session_id, out)


_results.store_analysis = store_analysis

_retry = _queue.SQLiteJobQueue.retry


def retry(self, job_id):
    with _lock:
        first = job_id not in _state.setdefault("retried", set())
        _state["retried"].add(job_id)
    if first:  # the disk is still full when the job is first retried
        raise _sqlite_full()
    return _retry(self, job_id)


_queue.SQLiteJobQueue.retry = retry

_write = _db.Database.write


@contextlib.contextmanager
def write(self, *args, **kwargs):
    with _lock:
        failing = _state["writes_failing"] > 0
        if failing:
            _state["writes_failing"] -= 1
    if failing:
        raise _sqlite_full()
    with _write(self, *args, **kwargs) as w:
        yield w


_db.Database.write = write
''' % {"raw_marker": RAW_MARKER, "db_full": NOTES_DB_FULL, "results_full": NOTES_RESULTS_FULL}


@pytest.fixture(scope="module")
def full(tmp_path_factory, bundles):
    root = tmp_path_factory.mktemp("disk-full")
    inject = root / "inject"
    inject.mkdir()
    (inject / "sitecustomize.py").write_text(FULL_DISK)
    path = os.pathsep.join(p for p in (str(inject), os.environ.get("PYTHONPATH", "")) if p)
    # a long lease: only recording the failure can end the job in time, never its lease running out
    server = ServerProcess(root / "srv", PYTHONPATH=path, THROWLAB_JOB_LEASE_S="300").start()
    admin = Api(server, ADMIN_EMAIL, ADMIN_PASSWORD)
    team = admin.ok("POST", "/teams", 201, json={"name": "Full disk"})
    ids = make_users(admin, team["id"], "full")
    yield {"server": server, "admin": admin, "athlete": ids["athlete"], "files": bundles(250.0, 1, 97)}
    server.stop()


def _counts(c) -> tuple[int, int, int]:
    a = c["admin"]
    return a.ok("GET", "/sessions", params={"limit": 1})["total"], a.ok("GET", "/jobs")["total"], \
        raw_file_count(c["server"])


def _staging_left(c) -> list[Path]:
    folder = c["server"].data / "raw" / ".staging"
    return list(folder.rglob("*")) if folder.exists() else []


def _insufficient_storage(c, r, name: str) -> None:
    assert r.status_code == 507, r.text
    body = r.json()
    assert body["detail"].startswith(f"{name}: the server's disk is full"), body
    assert "nothing" in body["detail"] and body["file"] == name, body
    assert str(c["server"].root) not in body["detail"], body  # no server path


def test_an_upload_that_fills_the_disk_answers_507_and_keeps_nothing(full):
    files = dict(full["files"])
    files["notes.txt"] = b"the disk fills up here: " + RAW_MARKER + b"\n"  # written after forearm.csv
    before = _counts(full)
    r = full["admin"].upload_zip(full["athlete"], zip_bytes(files), name="tuesday.zip")
    _insufficient_storage(full, r, "tuesday.zip")
    assert _counts(full) == before  # forearm.csv, written before the disk filled, is gone too
    assert _staging_left(full) == []


def test_an_upload_whose_transaction_meets_a_full_disk_answers_507_and_keeps_nothing(full):
    files = dict(full["files"])
    files["notes.txt"] = b"a session of its own\n"
    before = _counts(full)
    r = full["admin"].upload_zip(full["athlete"], zip_bytes(files), name="wednesday.zip", notes=NOTES_DB_FULL)
    _insufficient_storage(full, r, "wednesday.zip")
    assert _counts(full) == before
    assert _staging_left(full) == []
    # the same files are accepted once there is room
    ok = full["admin"].upload_zip(full["athlete"], zip_bytes(files), name="wednesday.zip")
    assert ok.status_code == 202, ok.text
    assert full["admin"].wait_job(ok.json()["job"]["id"])["status"] == "done"


def test_results_that_meet_a_full_disk_fail_their_job_at_once_saying_so(full):
    server, admin = full["server"], full["admin"]
    files = dict(full["files"])
    files["notes.txt"] = b"results that do not fit\n"
    up = admin.upload_zip(full["athlete"], zip_bytes(files), notes=NOTES_RESULTS_FULL)
    assert up.status_code == 202, up.text
    job = admin.wait_job(up.json()["job"]["id"], timeout=60)  # the lease is 300 s: not what ended it
    assert job["status"] == "failed" and job["attempts"] == 1, job
    assert "disk is full" in job["error"] and "retry" in job["error"], job
    assert "internal error" not in job["error"], job
    log = server.log.read_text()
    assert "could not record its failure" in log  # the first tries to record it met the full disk too
    assert "disk reserve" in log and (server.data / "disk_reserve").exists()  # given back, then made again
    assert "Task exception was never retrieved" not in log
    assert admin.ok("GET", f"/sessions/{up.json()['session']['id']}")["status"] == "failed"

    # retried while the disk is still full: 507, nothing changed
    r = admin.post(f"/jobs/{job['id']}/retry")
    assert r.status_code == 507 and r.json()["detail"].startswith("the server's disk is full"), r.text
    assert admin.ok("GET", f"/jobs/{job['id']}")["status"] == "failed"
    # with room again: the server writes as before, and the job can be retried
    retried = admin.ok("POST", f"/jobs/{job['id']}/retry", 202)
    assert admin.wait_job(retried["id"])["status"] == "done"
    other = dict(full["files"])
    other["notes.txt"] = b"after the full disk\n"
    r = admin.upload_zip(full["athlete"], zip_bytes(other))
    assert r.status_code == 202 and admin.wait_job(r.json()["job"]["id"])["status"] == "done", r.text


def test_a_failing_commit_leaves_the_single_writer_usable(tmp_path):
    """A ``COMMIT`` that fails (a full disk does it at commit time too; here a deferred foreign key) must not
    leave the writer inside the transaction: every later write would fail with "cannot start a transaction
    within a transaction"."""
    path = tmp_path / "t.db"
    conn = connect(path)
    migrate(conn)
    conn.close()
    db = Database(path)
    aborted = []
    try:
        with pytest.raises(sqlite3.IntegrityError):
            with db.write(on_abort=lambda: aborted.append(True)) as w:
                w.execute("PRAGMA defer_foreign_keys = ON")
                w.execute("INSERT INTO session_files (session_id, name, sha256, size) VALUES (424242, 'x', 'y', 1)")
        assert aborted == [True]
        with db.write() as w:
            w.execute("INSERT INTO teams (name, created_at) VALUES ('after', '2024-01-01T00:00:00Z')")
        with db.read() as r:
            assert r.execute("SELECT count(*) FROM session_files").fetchone()[0] == 0
            assert r.execute("SELECT count(*) FROM teams WHERE name = 'after'").fetchone()[0] == 1
    finally:
        db.close()


def test_the_disk_reserve_is_really_allocated_and_given_back(tmp_path):
    reserve = DiskReserve(tmp_path / "disk_reserve", size=1024 * 1024)
    assert reserve.ensure() and reserve.path.stat().st_size == 1024 * 1024
    assert reserve.path.stat().st_blocks * 512 >= 1024 * 1024  # blocks taken, not a sparse file
    assert oct(reserve.path.stat().st_mode & 0o777) == oct(0o600)
    assert reserve.release() and not reserve.path.exists()
    assert not reserve.release()
    assert reserve.ensure() and reserve.path.exists()
    assert DiskReserve.beside(tmp_path / "t.db", tmp_path) is not None


@pytest.mark.parametrize("exc, full", [
    (OSError(errno.ENOSPC, "No space left on device"), True),
    (OSError(errno.EDQUOT, "Disk quota exceeded"), True),
    (OSError(errno.EACCES, "Permission denied"), False),
    (sqlite3.OperationalError("database or disk is full"), True),
    (sqlite3.OperationalError("database is locked"), False),
    (ValueError("disk is full"), False),
])
def test_a_full_disk_is_recognised_from_the_os_and_from_sqlite(exc, full):
    assert is_disk_full(exc) is full


def test_a_request_body_that_meets_a_full_disk_answers_507(monkeypatch):
    """An upload is spooled to a temporary file while the request is received, before any route runs: a full
    disk there was FastAPI's 400 "There was an error parsing the body"; it is the same 507 as the store's."""
    from starlette.datastructures import UploadFile as StarletteUploadFile

    from throwlab.api import errors

    app = FastAPI()
    errors.install(app)

    @app.post("/up")
    async def up(file: UploadFile = File(...)) -> dict:
        return {"size": len(await file.read())}

    async def no_space(self, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    async def post() -> httpx.Response:
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t") as c:
            return await c.post("/up", files={"file": ("a.zip", b"x" * 2000)})

    assert asyncio.run(post()).status_code == 200
    monkeypatch.setattr(StarletteUploadFile, "write", no_space)
    r = asyncio.run(post())
    assert r.status_code == 507 and "disk is full" in r.json()["detail"], r.text
