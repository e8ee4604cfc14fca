"""Server tests: simulated bundles, a real uvicorn subprocess on loopback with a real SQLite file, API clients.

``ServerProcess`` starts ``python -m uvicorn --factory throwlab.api.main:create_app_from_env`` on a free port
of 127.0.0.1 with its settings in the environment, waits for ``/api/v1/health`` and can be stopped or killed
(-9). Its log is kept beside its database and printed when a start fails.
"""

from __future__ import annotations

import io
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Callable

import httpx
import pytest

from throwlab.formats.bundle import write_bundle
from throwlab.motion.simulate import SimulationSettings, simulate_session

API = "/api/v1"
ADMIN_EMAIL = "admin@test"
ADMIN_PASSWORD = "admin-password-1"
PASSWORD = "player-password-1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(predicate: Callable[[], object], timeout: float, what: str, interval: float = 0.05):
    """Poll ``predicate`` until it returns something truthy; fail the test after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(interval)


def wait_healthy(url: str, proc: subprocess.Popen, timeout: float, what: str) -> None:
    """Wait until ``GET {url}/api/v1/health`` answers 200; AssertionError when ``proc`` exits first or the time
    runs out (the message names ``what``)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"{what} exited with {proc.returncode}")
        try:
            if httpx.get(f"{url}{API}/health", timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise AssertionError(f"{what} did not answer within {timeout:.0f} s")


class ServerProcess:
    """A real throwlab server (uvicorn) on 127.0.0.1 with its own SQLite file under ``root``."""

    def __init__(self, root: Path, **env: str) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.db = self.root / "throwlab.db"
        self.data = self.root / "throwlab-data"
        self.extra_env = {k: str(v) for k, v in env.items()}
        self.port = 0
        self.proc: subprocess.Popen | None = None
        self.log = self.root / "server.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout: float = 60.0) -> "ServerProcess":
        self.port = free_port()
        env = {**os.environ, "THROWLAB_DB": str(self.db), "THROWLAB_ADMIN_EMAIL": ADMIN_EMAIL,
               "THROWLAB_ADMIN_PASSWORD": ADMIN_PASSWORD, "THROWLAB_WORKERS": "1", **self.extra_env}
        log = open(self.log, "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "uvicorn", "--factory", "throwlab.api.main:create_app_from_env",
             "--host", "127.0.0.1", "--port", str(self.port), "--log-level", "warning"],
            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        log.close()
        try:
            wait_healthy(self.url, self.proc, timeout, "the server")
        except AssertionError as e:
            self.kill()
            raise AssertionError(f"{e}:\n{self.log.read_text()}") from None
        return self

    def children(self) -> list[int]:
        """Pids of the server's child processes (its workers), from /proc."""
        out = []
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
                except (OSError, IndexError, ValueError):
                    continue
                if self.proc is not None and ppid == self.proc.pid:
                    out.append(int(d.name))
        return out

    def kill(self) -> None:
        """kill -9 the server process only (its workers must notice and exit by themselves)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(timeout=10)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)


class Api:
    """An httpx client for one user: bearer token (default) or browser-style cookie + CSRF token."""

    def __init__(self, server: ServerProcess, email: str, password: str, mode: str = "bearer") -> None:
        self.client = httpx.Client(base_url=server.url + API, timeout=60.0)
        r = self.client.post("/auth/login", json={"email": email, "password": password})
        assert r.status_code == 200, r.text
        self.user = r.json()["user"]
        self.csrf = r.json()["csrf_token"]
        self.mode = mode
        if mode == "bearer":
            t = self.client.post("/auth/tokens", json={"name": "tests"}, headers={"X-CSRF-Token": self.csrf})
            assert t.status_code == 201, t.text
            self.client.cookies.clear()
            self.client.headers["Authorization"] = f"Bearer {t.json()['token']}"
        else:
            self.client.headers["X-CSRF-Token"] = self.csrf

    def request(self, method: str, path: str, **kw) -> httpx.Response:
        return self.client.request(method, path, **kw)

    def get(self, path: str, **kw) -> httpx.Response:
        return self.client.get(path, **kw)

    def post(self, path: str, **kw) -> httpx.Response:
        return self.client.post(path, **kw)

    def patch(self, path: str, **kw) -> httpx.Response:
        return self.client.patch(path, **kw)

    def ok(self, method: str, path: str, status: int = 200, **kw):
        r = self.client.request(method, path, **kw)
        assert r.status_code == status, f"{method} {path}: {r.status_code} {r.text[:500]}"
        return r.json() if r.content else None

    def upload_zip(self, athlete_id: int, data: bytes, name: str = "session.zip", **form) -> httpx.Response:
        return self.client.post("/sessions", data={"athlete_id": str(athlete_id), **form},
                                files={"bundle": (name, data, "application/zip")})

    def upload_files(self, athlete_id: int, files: dict[str, bytes], **form) -> httpx.Response:
        return self.client.post("/sessions", data={"athlete_id": str(athlete_id), **form},
                                files=[("files", (n, c, "text/csv" if n.endswith(".csv") else "application/json"))
                                       for n, c in files.items()])

    def wait_job(self, job_id: int, timeout: float = 60.0) -> dict:
        def done():
            j = self.ok("GET", f"/jobs/{job_id}")
            return j if j["status"] in ("done", "failed") else None

        return wait_for(done, timeout, f"job {job_id}")


def make_users(admin: Api, team_id: int, prefix: str) -> dict:
    """A coach, a staff member and a player (linked to a new athlete) of ``team_id``; returns their ids."""
    ids = {}
    for role in ("coach", "staff", "player"):
        u = admin.ok("POST", "/users", 201, json={"email": f"{prefix}-{role}@test", "name": f"{prefix} {role}",
                                                  "role": role, "password": PASSWORD})
        ids[role] = u["id"]
        if role in ("coach", "staff"):
            admin.ok("PUT", f"/teams/{team_id}/members/{u['id']}", 204)
    a = admin.ok("POST", "/athletes", 201, json={"team_id": team_id, "name": f"{prefix} athlete",
                                                 "user_id": ids["player"]})
    ids["athlete"] = a["id"]
    return ids


# --------------------------------------------------------------------------------------------- bundles


def bundle_files(fs_hz: float, n_throws: int, seed: int, handedness: str = "right") -> dict[str, bytes]:
    """A simulated session bundle's files (with session.json and an extra notes.txt kept verbatim)."""
    sim = simulate_session(SimulationSettings(fs_hz=fs_hz, n_throws=n_throws, seed=seed, handedness=handedness))
    with tempfile.TemporaryDirectory() as tmp:
        write_bundle(tmp, sim.recording, sim.athlete, extra_files={"notes.txt": f"seed {seed}\n"})
        return {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir())}


def zip_bytes(files: dict[str, bytes], folder: str = "") -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, content in files.items():
            zf.writestr(folder + name, content)
    return buf.getvalue()


@pytest.fixture(scope="session")
def bundles():
    """Simulated bundles by (fs_hz, n_throws, seed[, handedness]) → {name: bytes}, made once per run."""
    cache: dict = {}

    def get(fs_hz: float, n_throws: int, seed: int, handedness: str = "right") -> dict[str, bytes]:
        key = (fs_hz, n_throws, seed, handedness)
        if key not in cache:
            cache[key] = bundle_files(fs_hz, n_throws, seed, handedness)
        return cache[key]

    return get


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    """One real server for the flow, access and bad-input tests (8 MB upload limit)."""
    s = ServerProcess(tmp_path_factory.mktemp("server"), THROWLAB_MAX_UPLOAD_MB="8").start()
    yield s
    s.stop()


@pytest.fixture(scope="session")
def admin(server) -> Api:
    return Api(server, ADMIN_EMAIL, ADMIN_PASSWORD)


def raw_file_count(server: ServerProcess) -> int:
    root = server.data / "raw"
    return sum(1 for p in root.rglob("*") if p.is_file()) if root.exists() else 0


def jdump(obj) -> str:
    return json.dumps(obj, indent=1)[:2000]
