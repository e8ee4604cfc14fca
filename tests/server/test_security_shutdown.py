"""Security audit (issue 12, item 13): a SIGTERM to the whole process group shuts down in order.

systemd stops a service by sending SIGTERM to every process of it at once; Ctrl+C in a terminal sends SIGINT
to the whole foreground group. The worker processes died of it first, the server saw a broken pool and counted
the running job as a failed attempt (three such restarts failed a job for good). Now the workers ignore both
signals; the server stops claiming, gives the running job back to the queue without counting the attempt and
then stops the workers itself. Checked with a real ``throwlab serve`` in its own process group.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, API, Api, free_port, make_users, wait_for, zip_bytes


class Serve:
    """``throwlab serve`` as systemd runs it: its own session and process group (pgid = its pid)."""

    def __init__(self, root: Path, **env: str) -> None:
        self.root = root
        self.db = root / "throwlab.db"
        self.env = {**os.environ, "THROWLAB_ADMIN_EMAIL": ADMIN_EMAIL, "THROWLAB_ADMIN_PASSWORD": ADMIN_PASSWORD,
                    "THROWLAB_WORKERS": "1", **env}
        self.log = root / "serve.log"
        self.proc: subprocess.Popen | None = None
        self.port = 0

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> "Serve":
        self.root.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen([sys.executable, "-m", "throwlab", "serve", "--db", str(self.db),
                                          "--port", str(self.port)], env=self.env, stdout=log,
                                         stderr=subprocess.STDOUT, start_new_session=True)

        def up() -> bool:
            if self.proc.poll() is not None:
                raise AssertionError(f"throwlab serve exited with {self.proc.returncode}:\n{self.log.read_text()}")
            try:
                return httpx.get(f"{self.url}{API}/health", timeout=1.0).status_code == 200
            except httpx.HTTPError:
                return False

        wait_for(up, 60, "throwlab serve")
        return self

    def group(self) -> list[int]:
        """Pids of the processes in its process group (the server and its workers)."""
        out = []
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
                except OSError:
                    continue
                if int(fields[2]) == self.proc.pid and fields[0] != "Z":
                    out.append(int(d.name))
        return out

    def kill_group(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)


def _job(db: Path, job_id: int) -> tuple[str, int]:
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        return conn.execute("SELECT status, attempts FROM jobs WHERE id = ?", (job_id,)).fetchone()
    finally:
        conn.close()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_to_the_whole_group_gives_the_running_job_back_uncounted(tmp_path, bundles, sig):
    # slow stages keep the job running when the signal comes; a long lease: the restart must not need it
    first = Serve(tmp_path / "srv", THROWLAB_TEST_WORKER_STAGE_DELAY_S="0.6", THROWLAB_JOB_LEASE_S="300").start()
    try:
        admin = Api(first, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "Stop"})
        ids = make_users(admin, team["id"], "stop")
        up = admin.upload_zip(ids["athlete"], zip_bytes(bundles(250.0, 2, 57)))
        assert up.status_code == 202, up.text
        jid = up.json()["job"]["id"]

        def mid_job():
            j = admin.ok("GET", f"/jobs/{jid}")
            return j if j["status"] == "running" and 0.1 < j["progress"] < 0.9 else None

        wait_for(mid_job, 30, "the job to be half-way")
        assert len(first.group()) >= 3, "the server and its worker processes share its process group"
        admin.client.close()
        os.killpg(first.proc.pid, sig)  # what systemd's stop (or Ctrl+C) does
        # uvicorn re-raises the signal once it has shut down (its conventional exit status): ended by it, cleanly
        assert first.proc.wait(timeout=30) in (0, -sig), first.log.read_text()[-3000:]
        assert "Application shutdown complete" in first.log.read_text()
        wait_for(lambda: not first.group(), 10, "every process of the group to end")
    finally:
        first.kill_group()
    assert _job(first.db, jid) == ("queued", 0), first.log.read_text()[-3000:]

    second = Serve(tmp_path / "srv").start()
    try:
        admin = Api(second, ADMIN_EMAIL, ADMIN_PASSWORD)
        job = admin.wait_job(jid, timeout=60)
        assert job["status"] == "done" and job["attempts"] == 1, job
        assert admin.ok("GET", f"/sessions/{up.json()['session']['id']}")["status"] == "analysed"
        os.killpg(second.proc.pid, signal.SIGTERM)
        assert second.proc.wait(timeout=30) in (0, -signal.SIGTERM)
    finally:
        second.kill_group()
