"""``throwlab serve`` and ``throwlab demo`` as real processes (through ``throwlab.cli_server`` until the main
``throwlab`` command registers them)."""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys

import httpx

from throwlab.cli_server import add_server_parsers

from .conftest import API, free_port, wait_for

CMD = [sys.executable, "-m", "throwlab.cli_server"]


def test_the_parsers_register_serve_and_demo():
    p = argparse.ArgumentParser()
    add_server_parsers(p.add_subparsers(dest="command", required=True))
    a = p.parse_args(["serve", "--db", "x.db", "--port", "9000"])
    assert (a.command, str(a.db), a.host, a.port, callable(a.func)) == ("serve", "x.db", "127.0.0.1", 9000, True)
    d = p.parse_args(["demo"])
    assert (d.port, d.host, callable(d.func)) == (8000, "127.0.0.1", True)


def _start(args, env=None, **kw) -> subprocess.Popen:
    return subprocess.Popen([*CMD, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}, **kw)


def _health(port: int) -> bool:
    try:
        return httpx.get(f"http://127.0.0.1:{port}{API}/health", timeout=1).status_code == 200
    except httpx.HTTPError:
        return False


def test_serve_creates_the_database_and_refuses_a_second_server_on_it(tmp_path):
    port = free_port()
    db = tmp_path / "team.db"
    proc = _start(["serve", "--db", str(db), "--port", str(port)], env={"THROWLAB_ADMIN_PASSWORD": ""})
    try:
        wait_for(lambda: _health(port) or proc.poll() is not None, 60, "the server")
        assert proc.poll() is None
        assert db.exists() and (tmp_path / "team-data" / "secret_key").exists()
        assert oct((tmp_path / "team-data" / "secret_key").stat().st_mode & 0o777) == "0o600"
        second = subprocess.run([*CMD, "serve", "--db", str(db), "--port", str(free_port())], capture_output=True,
                                text=True, timeout=60)
        assert second.returncode == 2 and "another throwlab server" in second.stderr
        taken = subprocess.run([*CMD, "serve", "--db", str(tmp_path / "other.db"), "--port", str(port)],
                               capture_output=True, text=True, timeout=60)
        assert taken.returncode == 2 and f"127.0.0.1:{port}" in taken.stderr
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    password = re.search(r"created the first admin: admin@localhost / (\S+)", out).group(1)
    assert proc.returncode == 0, out
    # the data survives a restart; the generated admin password works
    proc = _start(["serve", "--db", str(db), "--port", str(port)])
    try:
        wait_for(lambda: _health(port), 60, "the restarted server")
        r = httpx.post(f"http://127.0.0.1:{port}{API}/auth/login",
                       json={"email": "admin@localhost", "password": password})
        assert r.status_code == 200, r.text
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    assert "created the first admin" not in out


def test_demo_prints_the_url_and_logins_and_serves_the_seeded_team(tmp_path):
    port = free_port()
    proc = _start(["demo", "--port", str(port), "--dir", str(tmp_path / "demo")])
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            if "Ctrl+C stops the server" in line:
                break
        out = "".join(lines)
        assert "simulating and analysing" in out and f"http://127.0.0.1:{port}" in out, out
        wait_for(lambda: _health(port), 30, "the demo server")
        logins = dict(re.findall(r"^\s+(\S+@demo)\s+\w+\s+(\S+)$", out, flags=re.M))
        assert set(logins) == {"admin@demo", "coach1@demo", "coach2@demo", "staff1@demo", "player1@demo",
                               "player2@demo", "player3@demo", "player4@demo"}
        c = httpx.Client(base_url=f"http://127.0.0.1:{port}{API}")
        assert c.post("/auth/login", json={"email": "coach1@demo", "password": logins["coach1@demo"]}).status_code == 200
        athletes = c.get("/athletes").json()["items"]
        assert len(athletes) == 4 and sorted(a["handedness"] for a in athletes) == ["left", "right", "right", "right"]
        sessions = c.get("/sessions", params={"limit": 500}).json()
        throws = c.get("/throws", params={"limit": 500}).json()
        assert sessions["total"] >= 16 and all(s["status"] == "analysed" for s in sessions["items"])
        days = {s["recorded_at"][:10] for s in sessions["items"]}
        assert len(days) >= 4
        assert 2 * sessions["total"] <= throws["total"] <= 4 * sessions["total"]
        flags = c.get("/flags").json()
        assert 2 <= flags["total"] <= 12 and {f["source"] for f in flags["items"]} == {"rule", "manual"}
        assert c.get("/sensors").json()["total"] == 8 and c.get("/setups").json()["total"] == sessions["total"]
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    assert proc.returncode == 0
