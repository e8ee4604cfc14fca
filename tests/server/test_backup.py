"""``throwlab backup`` / ``throwlab restore`` (issue 13.3) against a real server under upload load.

Before: nothing; a plain ``cp`` of the database while the server ran gave an empty database that still passed
``integrity_check``. Now a backup taken while uploads keep arriving restores into a server that holds every
session the snapshot holds, with every raw file byte for byte, the same users (the same passwords and bearer
tokens: the secret key is carried), and the snapshot's unfinished jobs run to the end after the restore.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import threading

import httpx
import pytest

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, API, PASSWORD, Api, ServerProcess, make_users, wait_for, zip_bytes

CMD = [sys.executable, "-m", "throwlab"]


def _modes(root) -> set[str]:
    return {oct(p.stat().st_mode & 0o777) for p in root.rglob("*")}


@pytest.fixture(scope="module")
def loaded(tmp_path_factory, bundles):
    server = ServerProcess(tmp_path_factory.mktemp("backup-src")).start()
    admin = Api(server, ADMIN_EMAIL, ADMIN_PASSWORD)
    team = admin.ok("POST", "/teams", 201, json={"name": "Backup"})
    ids = make_users(admin, team["id"], "bak")
    coach = Api(server, "bak-coach@test", PASSWORD)
    first = coach.upload_zip(ids["athlete"], zip_bytes(bundles(250.0, 1, 301)))
    assert first.status_code == 202, first.text
    assert coach.wait_job(first.json()["job"]["id"], 120)["status"] == "done"
    yield {"server": server, "coach": coach, "athlete": ids["athlete"], "root": tmp_path_factory.mktemp("backup")}
    server.stop()


def test_a_backup_under_upload_load_restores_every_session_file_and_login(loaded, bundles):
    server, coach, root = loaded["server"], loaded["coach"], loaded["root"]
    accepted, errors = [], []

    def upload() -> None:   # uploads keep arriving while the backup runs
        for seed in range(310, 316):
            r = coach.upload_zip(loaded["athlete"], zip_bytes(bundles(250.0, 1, seed)))
            (accepted if r.status_code == 202 else errors).append(r)

    bundles(250.0, 1, 310)   # the first one made before the thread starts: the uploads overlap the backup
    t = threading.Thread(target=upload)
    t.start()
    wait_for(lambda: accepted or errors, 60, "the first upload under load")
    out = root / "backup-1"
    r = subprocess.run([*CMD, "backup", str(out), "--db", str(server.db)], capture_output=True, text=True,
                       timeout=300)
    t.join(timeout=300)
    assert r.returncode == 0, r.stderr
    assert not errors, [e.text for e in errors]
    manifest = json.loads((out / "manifest.json").read_text())
    assert 2 <= manifest["sessions"] <= 1 + len(accepted) and manifest["secret_key"]
    assert _modes(out) <= {"0o600", "0o700"}
    for p in (out / "raw").rglob("*"):
        if p.is_file():
            assert hashlib.sha256(p.read_bytes()).hexdigest() == p.name
    # restore into a new place, serve it
    new_root = root / "restored"
    new_root.mkdir()
    r = subprocess.run([*CMD, "restore", str(out), "--db", str(new_root / "throwlab.db")], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    again = subprocess.run([*CMD, "restore", str(out), "--db", str(new_root / "throwlab.db")],
                           capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "exists" in again.stderr
    restored = ServerProcess(new_root, THROWLAB_ADMIN_PASSWORD="").start()
    try:
        # the coach's bearer token from before the backup works on the restored server (same key, same rows)
        old_token = coach.client.headers["Authorization"]
        same = Api.__new__(Api)
        same.client = httpx.Client(base_url=restored.url + API, timeout=60.0, headers={"Authorization": old_token})
        sessions = same.ok("GET", "/sessions", params={"limit": 100})
        assert sessions["total"] == manifest["sessions"]
        for s in sessions["items"]:
            detail = same.ok("GET", f"/sessions/{s['id']}")
            for f in detail["files"]:
                body = same.get(f"/sessions/{s['id']}/files/{f['name']}")
                assert body.status_code == 200 and hashlib.sha256(body.content).hexdigest() == f["sha256"], f
        # jobs the snapshot had queued or running finish on the restored server
        wait_for(lambda: all(j["status"] in ("done", "failed") for j in
                             same.ok("GET", "/jobs", params={"limit": 100})["items"]), 240, "the restored jobs")
        assert {j["status"] for j in same.ok("GET", "/jobs", params={"limit": 100})["items"]} == {"done"}
        Api(restored, "bak-coach@test", PASSWORD)   # and the password
    finally:
        restored.stop()


def test_backup_refuses_a_used_folder_and_a_missing_database(loaded, tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    r = subprocess.run([*CMD, "backup", str(tmp_path / "full"), "--db", str(loaded["server"].db)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "not empty" in r.stderr
    r = subprocess.run([*CMD, "backup", str(tmp_path / "b"), "--db", str(tmp_path / "none.db")],
                       capture_output=True, text=True, timeout=60, env={**os.environ})
    assert r.returncode == 2 and "no such database" in r.stderr
    r = subprocess.run([*CMD, "restore", str(tmp_path), "--db", str(tmp_path / "n.db")], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "not a throwlab backup" in r.stderr
