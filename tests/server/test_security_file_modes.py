"""Security audit (issue 12, item 10): the server's files are its user's alone, whatever the umask.

Under the common umask 022 the database and its WAL were 0644 and the data folders 0755: any local user could
copy the password hashes and the athletes' health data. Now the database, its ``-wal`` and ``-shm``, the raw
files, the secret key, the server lock and the disk reserve are 0600 and every folder of the data folder 0700,
with a server started under umask 022 — and a data folder an older version left loose is tightened at start.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import stat
from pathlib import Path

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, Api, ServerProcess, make_users, zip_bytes


@contextlib.contextmanager
def umask(mask: int):
    """The test process's umask (inherited by the server it starts) set to ``mask``."""
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def _loose(server: ServerProcess) -> list[str]:
    """Everything of the server's that another local user could read or enter: the database and its side
    files, and every folder and file under the data folder."""
    out = []
    for suffix in ("", "-wal", "-shm"):
        p = server.db.with_name(server.db.name + suffix)
        if p.exists() and _mode(p) != 0o600:
            out.append(f"{p.name}: {_mode(p):o}")
    if _mode(server.data) != 0o700:
        out.append(f"{server.data.name}/: {_mode(server.data):o}")
    for p in server.data.rglob("*"):
        want = 0o700 if p.is_dir() else 0o600
        if _mode(p) != want:
            out.append(f"{p.relative_to(server.data)}: {_mode(p):o}")
    return out


def _upload_and_analyse(server: ServerProcess, files: dict[str, bytes], prefix: str) -> None:
    admin = Api(server, ADMIN_EMAIL, ADMIN_PASSWORD)
    team = admin.ok("POST", "/teams", 201, json={"name": f"Modes {prefix}"})
    ids = make_users(admin, team["id"], prefix)
    up = admin.upload_zip(ids["athlete"], zip_bytes(files))
    assert up.status_code == 202, up.text
    assert admin.wait_job(up.json()["job"]["id"])["status"] == "done"


def test_a_server_started_under_umask_022_keeps_everything_private(tmp_path, bundles):
    with umask(0o022):
        server = ServerProcess(tmp_path / "srv").start()
    try:
        _upload_and_analyse(server, bundles(250.0, 1, 91), "modes")
        # while it runs: the WAL and the shared-memory file exist and hold the latest writes
        assert server.db.with_name(server.db.name + "-wal").exists()
        assert server.db.with_name(server.db.name + "-shm").exists()
        raw_files = [p for p in (server.data / "raw").rglob("*") if p.is_file()]
        assert len(raw_files) >= 4, raw_files  # the bundle's files are stored
        assert (server.data / "secret_key").exists() and (server.data / "server.lock").exists()
        assert _loose(server) == []
    finally:
        server.stop()
    assert _loose(server) == []


def test_a_data_folder_left_loose_by_an_older_version_is_tightened_at_start(tmp_path, bundles):
    root = tmp_path / "old"
    server = ServerProcess(root)
    with umask(0o022):
        data = server.data
        (data / "raw" / "ab" / "cd").mkdir(parents=True)
        stray = data / "raw" / "ab" / "cd" / ("ab" + "cd" + "0" * 60)
        stray.write_bytes(b"an older version's raw file\n")
        (data / "secret_key").write_text("an-older-secret-key-of-enough-length-0123456789\n")
        conn = sqlite3.connect(server.db)
        conn.execute("PRAGMA journal_mode = WAL")
        conn.execute("CREATE TABLE leftover (x)")
        conn.close()
        for p in (data, data / "raw", data / "raw" / "ab", stray, data / "secret_key", server.db):
            assert _mode(p) in (0o755, 0o644), (p, oct(_mode(p)))  # as SQLite and mkdir made them
        server.start()
    try:
        _upload_and_analyse(server, bundles(250.0, 1, 92), "tight")
        assert _loose(server) == []
    finally:
        server.stop()


def test_a_live_sessions_stream_file_is_private_too(tmp_path):
    """A live session's raw stream file (data/live/<id>.txt, created when the session is) was 0644."""
    with umask(0o022):
        server = ServerProcess(tmp_path / "live").start()
    try:
        admin = Api(server, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "Modes live"})
        ids = make_users(admin, team["id"], "modeslive")
        admin.ok("POST", "/live", 201, json={"athlete_id": ids["athlete"]})
        streams = list((server.data / "live").glob("*.txt"))
        assert streams and all(_mode(p) == 0o600 for p in streams), [(p.name, oct(_mode(p))) for p in streams]
        assert _loose(server) == []
    finally:
        server.stop()
