"""Crashes: kill -9 the server in the middle of an analysis, start it again on the same files — the job is
picked up and completes, nothing is lost; a worker process killed mid-job is replaced and the job retried.

The analysis is slowed down in a controlled way by ``THROWLAB_TEST_WORKER_STAGE_DELAY_S`` (the worker sleeps
at each progress stage; off by default). Expired leases (a server that hangs) are covered in test_queue.py.
"""

from __future__ import annotations

import hashlib
import os
import sqlite3
import time

import pytest

from throwlab.jobs.metrics import throw_metrics

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, Api, ServerProcess, make_users, wait_for, zip_bytes
from .test_api_flow import reference


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _db_rows(db_path, sql, params=()):
    conn = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)
    try:
        return conn.execute(sql, params).fetchall()
    finally:
        conn.close()


def test_kill_9_mid_job_then_restart_completes_the_job_and_loses_nothing(tmp_path, bundles):
    # a long lease: only the restarted server's "requeue the dead server's jobs" can rescue the job in time
    env = {"THROWLAB_TEST_WORKER_STAGE_DELAY_S": "0.6", "THROWLAB_JOB_LEASE_S": "300"}
    first = ServerProcess(tmp_path / "srv", **env).start()
    try:
        admin = Api(first, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "Crash"})
        ids = make_users(admin, team["id"], "crash")
        files = bundles(250.0, 3, 51)
        up = admin.upload_zip(ids["athlete"], zip_bytes(files))
        assert up.status_code == 202, up.text
        sid, jid = up.json()["session"]["id"], up.json()["job"]["id"]

        def mid_job():
            j = admin.ok("GET", f"/jobs/{jid}")
            return j if j["status"] == "running" and 0.1 < j["progress"] < 0.9 else None

        seen = wait_for(mid_job, 30, "the job to be half-way")
        workers = first.children()
        assert workers, "the server should have worker processes"
    finally:
        first.kill()
    assert _db_rows(first.db, "SELECT status, attempts FROM jobs WHERE id = ?", (jid,)) == [("running", 1)]
    wait_for(lambda: not any(_alive(p) for p in workers), 10, "the dead server's workers to exit")

    second = ServerProcess(tmp_path / "srv", THROWLAB_JOB_LEASE_S="300").start()
    try:
        admin = Api(second, ADMIN_EMAIL, ADMIN_PASSWORD)
        job = admin.wait_job(jid, timeout=60)
        assert job["status"] == "done" and job["attempts"] == 2, job
        assert seen["stage"]  # progress was visible while it ran
        ref = reference(tmp_path, files)
        listed = admin.ok("GET", "/throws", params={"session_id": sid, "sort": "recorded_at"})["items"]
        assert len(listed) == len(ref["throws"]) == 3
        for item, th in zip(sorted(listed, key=lambda t: t["index"]), ref["throws"]):
            assert item["peak_elbow_varus_torque_nm"] == pytest.approx(throw_metrics(th)["peak_elbow_varus_torque_nm"])
        session = admin.ok("GET", f"/sessions/{sid}")
        assert session["status"] == "analysed"
        assert {f["name"]: f["sha256"] for f in session["files"]} == \
            {n: hashlib.sha256(c).hexdigest() for n, c in files.items()}
        assert admin.get(f"/sessions/{sid}/files/forearm.csv").content == files["forearm.csv"]
        assert admin.ok("GET", "/sessions")["total"] == 1 and admin.ok("GET", "/jobs")["total"] == 1
        assert admin.ok("GET", "/athletes")["total"] == 1 and admin.ok("GET", "/users")["total"] == 4
        assert _db_rows(second.db, "SELECT count(*) FROM throws") == [(3,)]
    finally:
        second.stop()


def test_a_worker_killed_mid_job_is_replaced_and_the_job_retried(tmp_path, bundles):
    srv = ServerProcess(tmp_path / "srv", THROWLAB_TEST_WORKER_STAGE_DELAY_S="0.6", THROWLAB_JOB_LEASE_S="4").start()
    try:
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "Worker"})
        ids = make_users(admin, team["id"], "worker")
        up = admin.upload_zip(ids["athlete"], zip_bytes(bundles(250.0, 2, 52)))
        jid = up.json()["job"]["id"]
        wait_for(lambda: admin.ok("GET", f"/jobs/{jid}")["progress"] > 0.1, 30, "the job to start")
        before = srv.children()
        # the busy worker is the one using CPU time; killing every worker makes sure it is among them
        for pid in before:
            os.kill(pid, 9)
        job = admin.wait_job(jid, timeout=90)
        assert job["status"] == "done" and job["attempts"] == 2, job
        assert admin.ok("GET", "/throws", params={"session_id": up.json()["session"]["id"]})["total"] == 2
        after = srv.children()
        assert after and not set(after) & set(before)
        time.sleep(0.2)
        assert admin.upload_zip(ids["athlete"], zip_bytes(bundles(250.0, 1, 53))).status_code == 202
    finally:
        srv.stop()
