"""Security audit (issue 12, item 11): raw files no session refers to are collected, never a file in use.

A crash mid-upload, or an upload that failed after its files were written, left raw files behind for ever
(``RawStore.delete`` had no caller): a disk slowly filled with data nobody could see or delete. Now an upload's
files are staged and promoted into the store by the transaction that commits them, staging folders left by a
crash are swept at start-up, and a collector (at start-up and every ``THROWLAB_RAW_GC_INTERVAL_S``) removes
files no session refers to once they are older than ``THROWLAB_RAW_GC_GRACE_S``.

Checked: orphans of every kind are gone after a restart while every file a session uses stays; a collector
running every 50 ms with a 1 s grace period, while uploads run concurrently and unreferenced copies of exactly
the bytes they send keep appearing in the store, loses none of their files; a ``put`` that finds an old
unreferenced file (a live session's end) renews it so that the collector spares it.
"""

from __future__ import annotations

import hashlib
import os
import sqlite3
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from throwlab.services.sessions import collect_raw_garbage
from throwlab.store.db import Database, connect
from throwlab.store.migrate import migrate
from throwlab.store.raw import LocalRawStore, sha256_hex

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, Api, ServerProcess, make_users, wait_for, zip_bytes

TWO_HOURS_S = 2 * 3600.0


def _age(p: Path, seconds: float) -> None:
    t = time.time() - seconds
    os.utime(p, (t, t))


def _stored(server: ServerProcess) -> set[str]:
    root = server.data / "raw"
    return {p.name for p in root.rglob("*") if p.is_file() and len(p.name) == 64 and ".staging" not in p.parts}


def _staged(server: ServerProcess) -> list[Path]:
    return [p for p in (server.data / "raw" / ".staging").rglob("*")] if (server.data / "raw" / ".staging").exists() \
        else []


def _referenced(server: ServerProcess) -> set[str]:
    conn = sqlite3.connect(f"file:{server.db}?mode=ro", uri=True)
    try:
        return {r[0] for r in conn.execute("SELECT sha256 FROM session_files")}
    finally:
        conn.close()


def _plant(server: ServerProcess, data: bytes, age_s: float) -> Path:
    """``data`` in the raw store as a crash would leave it (no session refers to it), ``age_s`` old; written
    atomically (a copy of the same bytes may be in use)."""
    key = sha256_hex(data)
    path = server.data / "raw" / key[:2] / key[2:4] / key
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".plant-{threading.get_ident()}-{key[:8]}")
    tmp.write_bytes(data)
    _age(tmp, age_s)
    os.replace(tmp, path)
    return path


def test_orphans_left_by_crashes_are_removed_at_start_and_files_in_use_are_kept(tmp_path, bundles):
    server = ServerProcess(tmp_path / "srv").start()
    try:
        admin = Api(server, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "Orphans"})
        ids = make_users(admin, team["id"], "orph")
        files = bundles(250.0, 1, 71)
        up = admin.upload_zip(ids["athlete"], zip_bytes(files))
        assert up.status_code == 202, up.text
        sid = up.json()["session"]["id"]
        assert admin.wait_job(up.json()["job"]["id"])["status"] == "done"
    finally:
        server.stop()
    in_use = _referenced(server)
    assert in_use == {hashlib.sha256(c).hexdigest() for c in files.values()}
    raw = server.data / "raw"
    for key in in_use:  # old, but referenced: kept
        _age(raw / key[:2] / key[2:4] / key, TWO_HOURS_S)

    # a crash between a file's promotion and its commit (or an older version's failed upload): old, unreferenced
    old_orphan = _plant(server, b"an upload that never committed\n", TWO_HOURS_S)
    # a crash in the middle of writing a file
    partial = raw / "ab" / "cd" / ".partial-k3j2h1"
    partial.parent.mkdir(parents=True, exist_ok=True)
    partial.write_bytes(b"half a fi")
    _age(partial, TWO_HOURS_S)
    # a crash (kill -9) while a worker was staging an upload: its staging folder, however recent
    staged = raw / ".staging" / ("f" * 32) / sha256_hex(b"staged, never committed\n")
    staged.parent.mkdir(parents=True)
    staged.write_bytes(b"staged, never committed\n")
    # unreferenced but recent: within the grace period (a direct put about to be committed) — kept for now
    recent = _plant(server, b"written a moment ago\n", 0.0)

    second = ServerProcess(tmp_path / "srv").start()
    try:
        assert not old_orphan.exists() and not partial.exists()
        assert _staged(second) == []
        assert recent.exists()
        assert _stored(second) == in_use | {recent.name}
        admin = Api(second, ADMIN_EMAIL, ADMIN_PASSWORD)
        for name, content in files.items():
            assert admin.get(f"/sessions/{sid}/files/{name}").content == content
        # and the kept session can be analysed again from its raw files
        job = admin.ok("POST", f"/sessions/{sid}/reanalyze", 202)
        assert admin.wait_job(job["id"])["status"] == "done"
    finally:
        second.stop()


#: Loaded by the server process (``sitecustomize`` on its PYTHONPATH): the collector runs right after each
#: upload's check, before its commit — the interleaving a naive collector loses, made certain.
GC_BETWEEN_CHECK_AND_COMMIT = """
from pathlib import Path

from throwlab.jobs import runner as _runner

_check_upload = _runner.JobRunner.check_upload


async def check_upload(self, *args, **kwargs):
    check = await _check_upload(self, *args, **kwargs)
    from throwlab.services.sessions import collect_raw_garbage
    from throwlab.store.raw import LocalRawStore

    collect_raw_garbage(self.queue.db, LocalRawStore(Path(self.raw_config.root)), 3600.0)
    return check


_runner.JobRunner.check_upload = check_upload
"""


def _injected(tmp_path: Path, code: str) -> dict:
    """The environment of a server whose processes load ``code`` first (as ``sitecustomize``)."""
    folder = tmp_path / "inject"
    folder.mkdir()
    (folder / "sitecustomize.py").write_text(code)
    return {"PYTHONPATH": os.pathsep.join(p for p in (str(folder), os.environ.get("PYTHONPATH", "")) if p)}


def _upload_all(server: ServerProcess, uploads: list[dict[str, bytes]], parallel: int) -> tuple[Api, list[dict]]:
    admin = Api(server, ADMIN_EMAIL, ADMIN_PASSWORD)
    team = admin.ok("POST", "/teams", 201, json={"name": "Race"})
    athletes = [make_users(admin, team["id"], f"race{i}")["athlete"] for i in range(parallel)]

    def send(i: int) -> dict:
        client = Api(server, ADMIN_EMAIL, ADMIN_PASSWORD)
        r = client.upload_zip(athletes[i % parallel], zip_bytes(uploads[i]))
        assert r.status_code == 202, r.text
        return r.json()

    with ThreadPoolExecutor(parallel) as pool:
        return admin, list(pool.map(send, range(len(uploads))))


def _all_files_served(admin: Api, answers: list[dict], uploads: list[dict[str, bytes]]) -> None:
    for a in answers:
        assert admin.wait_job(a["job"]["id"])["status"] == "done"
    for a, files in zip(answers, uploads):
        sid = a["session"]["id"]
        for name, content in files.items():
            r = admin.get(f"/sessions/{sid}/files/{name}")
            assert r.status_code == 200 and r.content == content, (sid, name, r.status_code, r.text[:200])
    job = admin.ok("POST", f"/sessions/{answers[-1]['session']['id']}/reanalyze", 202)  # reads the store again
    assert admin.wait_job(job["id"])["status"] == "done"


def test_the_collector_between_an_uploads_check_and_its_commit_takes_none_of_its_files(tmp_path, bundles):
    """The race a naive collector loses: an old unreferenced copy of a file is in the store, an upload of the
    same bytes finds it (and writes nothing), the collector deletes it, the upload commits a missing file."""
    env = _injected(tmp_path, GC_BETWEEN_CHECK_AND_COMMIT)
    server = ServerProcess(tmp_path / "srv", **env).start()
    uploads = [bundles(250.0, 1, 100 + i) for i in range(2)]
    try:
        for files in uploads:
            for content in files.values():
                _plant(server, content, TWO_HOURS_S)  # what a crash two hours ago left
        admin, answers = _upload_all(server, uploads, parallel=1)
        _all_files_served(admin, answers, uploads)
        assert _stored(server) == _referenced(server) and _staged(server) == []
    finally:
        server.stop()


def test_a_collector_running_constantly_never_takes_a_concurrent_uploads_files(tmp_path, bundles):
    server = ServerProcess(tmp_path / "srv", THROWLAB_RAW_GC_INTERVAL_S="0.05", THROWLAB_RAW_GC_GRACE_S="1").start()
    uploads = [bundles(250.0, 1, 110 + i) for i in range(6)]
    try:
        for files in uploads:
            for content in files.values():
                _plant(server, content, TWO_HOURS_S)
        orphan = _plant(server, b"an orphan no upload will claim\n", TWO_HOURS_S)
        admin, answers = _upload_all(server, uploads, parallel=3)
        _all_files_served(admin, answers, uploads)
        in_use = _referenced(server)
        assert len(in_use) == len({c for files in uploads for c in files.values()})
        wait_for(lambda: _stored(server) == in_use, 30, "the collector to leave exactly the files in use")
        assert not orphan.exists() and _staged(server) == []
    finally:
        server.stop()


def test_a_put_of_bytes_already_stored_renews_them_so_the_collector_spares_them(tmp_path):
    """A live session's end puts its files straight into the store and commits afterwards: an old
    unreferenced copy it finds must survive until then."""
    db_path = tmp_path / "t.db"
    conn = connect(db_path)
    migrate(conn)
    conn.close()
    db = Database(db_path)
    raw = LocalRawStore(tmp_path / "raw")
    try:
        kept, dropped = b"a live stream's bytes\n", b"nobody's bytes\n"
        for data in (kept, dropped):
            key = raw.put(data)
            _age(raw._path(key), TWO_HOURS_S)
        assert raw.put(kept) == sha256_hex(kept)  # found, not written: renewed
        report = collect_raw_garbage(db, raw, grace_s=3600.0)
        assert report.files == 1
        assert raw.exists(sha256_hex(kept)) and not raw.exists(sha256_hex(dropped))
        assert raw.get(sha256_hex(kept)) == kept
    finally:
        db.close()
