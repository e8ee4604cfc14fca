"""docker/ (issue 13.2), tested as far as a machine without base images allows: the compose file parses and
wires the image, the volume and the health check together; the Dockerfile runs a non-root user, copies only
files that exist, and its command and health check — run here, outside docker, with the image's environment —
serve the dashboard and pass.
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import httpx
import yaml

from tests.server.conftest import free_port, wait_healthy

ROOT = Path(__file__).resolve().parents[2]
DOCKER = ROOT / "docker"


def _instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) of the Dockerfile, continuation lines joined, comments dropped."""
    text = (DOCKER / "Dockerfile").read_text().replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def _final_stage() -> list[tuple[str, str]]:
    ins = _instructions()
    last_from = max(i for i, (k, _) in enumerate(ins) if k == "FROM")
    return ins[last_from:]


def _env(stage) -> dict[str, str]:
    env = {}
    for k, v in stage:
        if k == "ENV":
            env.update(dict(part.split("=", 1) for part in shlex.split(v)))
    return env


def test_compose_wires_the_image_the_volume_and_the_health_check():
    doc = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    svc = doc["services"]["throwlab"]
    assert (DOCKER / svc["build"]["context"] / svc["build"]["dockerfile"]).resolve() == DOCKER / "Dockerfile"
    volume, mount = svc["volumes"][0].split(":")
    assert volume in doc["volumes"] and mount == "/data"
    assert svc["ports"][0].endswith(":8000")
    assert "/api/v1/health" in " ".join(svc["healthcheck"]["test"])
    assert svc["stop_signal"] == "SIGTERM"


def test_the_dockerfile_runs_as_a_non_root_user_and_copies_only_what_exists():
    stage = _final_stage()
    kinds = [k for k, _ in stage]
    user = [v for k, v in stage if k == "USER"]
    assert user and user[-1] not in ("root", "0") and kinds.index("USER") < kinds.index("CMD")
    for k, v in _instructions():
        if k == "COPY" and not v.startswith("--from"):
            for src in shlex.split(v)[:-1]:
                assert (ROOT / src).exists(), src
    assert _env(stage)["THROWLAB_DB"].startswith("/data/")
    assert json.loads([v for k, v in stage if k == "VOLUME"][0]) == ["/data"]
    ignored = (ROOT / ".dockerignore").read_text()
    assert "!backend/" in ignored and "!frontend/" in ignored


def test_the_image_command_and_health_check_work_outside_docker(tmp_path):
    stage = _final_stage()
    cmd = json.loads([v for k, v in stage if k == "CMD"][0])
    health = json.loads([v for k, v in stage if k == "HEALTHCHECK"][0].split("CMD", 1)[1].strip())
    assert cmd[:4] == ["throwlab", "serve", "--host", "0.0.0.0"]
    port = str(free_port())
    cmd = [sys.executable, "-m", "throwlab", *cmd[1:-1], port]            # the image's port → a free one
    env = {**os.environ, **_env(stage), "THROWLAB_DB": str(tmp_path / "throwlab.db"), "THROWLAB_ADMIN_PASSWORD": ""}
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_healthy(f"http://127.0.0.1:{port}", proc, 90, "the image's command")
        assert proc.poll() is None
        assert httpx.get(f"http://127.0.0.1:{port}/", timeout=10).status_code == 200
        check = [sys.executable, *health[1:]]
        check[-1] = check[-1].replace(":8000/", f":{port}/")
        assert subprocess.run(check, timeout=30).returncode == 0
    finally:
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
    lines = [line for line in out.splitlines() if line.startswith("{")]
    assert lines and all(json.loads(line)["level"] for line in lines)   # THROWLAB_LOG_FORMAT=json from the image
