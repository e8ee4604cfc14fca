"""The wheel, installed outside the checkout (issue 13): it carries the dashboard's pages, the migrations and the
password list, and the commands that need ``httpx`` at run time import it. Before, ``GET /`` redirected to
/docs and ``/app.js`` was 404 (the app only looked for the checkout's frontend/), and ``throwlab stream``
failed on ``import httpx`` (declared in the test extra only).

The wheel is built by pip from a copy of this checkout's sources (build isolation: setuptools from the package index, as any
user's ``pip install`` does) and unpacked with ``--no-deps --target`` beside the test venv's dependencies; it is
run from a folder outside the checkout, with the checkout off the path.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path
from urllib.parse import urljoin

import httpx
import pytest

from tests.server.conftest import free_port, wait_healthy

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("wheel")
    src = out / "src"   # what an sdist holds: the build leaves its build/ folder there, not in the checkout
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, src / name)
    for folder in ("backend", "frontend"):
        shutil.copytree(ROOT / folder, src / folder, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out / "dist"),
                            str(src)], capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = (out / "dist").glob("throwlab-*.whl")
    target = out / "site"
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                           str(wheel)], capture_output=True, text=True, timeout=600)
    assert inst.returncode == 0, inst.stderr[-2000:]
    run_dir = out / "elsewhere"
    run_dir.mkdir()
    # only the installed copy on the path: not the checkout, not its editable install
    path = [p for p in sys.path if p and Path(p).resolve() != ROOT and "backend" not in Path(p).parts]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(target), *path]), "PYTHONNOUSERSITE": "1",
           "PYTHONUNBUFFERED": "1"}
    env.pop("THROWLAB_FRONTEND_DIR", None)
    return {"wheel": wheel, "target": target, "cwd": run_dir, "env": env}


def _python(installed: dict, code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=installed["cwd"], env=installed["env"],
                          capture_output=True, text=True, timeout=120)


def test_the_wheel_holds_the_pages_migrations_and_password_list(installed):
    names = set(zipfile.ZipFile(installed["wheel"]).namelist())
    pages = {p.relative_to(ROOT / "frontend").as_posix() for p in (ROOT / "frontend").rglob("*") if p.is_file()}
    assert {f"throwlab/_frontend/{p}" for p in pages} <= names
    migrations = {p.name for p in (ROOT / "backend/throwlab/store/migrations").glob("*.sql")}
    assert {f"throwlab/store/migrations/{m}" for m in migrations} <= names
    assert "throwlab/services/data/common-passwords.txt" in names
    r = _python(installed, "import throwlab, httpx; print(throwlab.__file__)")
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.strip()).is_relative_to(installed["target"]), r.stdout


def test_the_installed_server_serves_the_dashboard_and_the_stream_command_runs(installed):
    r = subprocess.run([sys.executable, "-m", "throwlab", "stream", "--help"], cwd=installed["cwd"],
                       env=installed["env"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "stream" in r.stdout, r.stderr
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "throwlab", "serve", "--db", "team.db", "--port", str(port)],
                            cwd=installed["cwd"], env=installed["env"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        base = f"http://127.0.0.1:{port}"

        wait_healthy(base, proc, 90, "the installed server")
        assert proc.poll() is None
        index = httpx.get(f"{base}/", timeout=10)
        assert index.status_code == 200 and "<html" in index.text.lower(), (index.status_code, index.text[:200])
        # every asset the page references, and every module those scripts import, transitively
        todo = [urljoin(f"{base}/", u) for u in re.findall(r'(?:src|href)="([^"]+)"', index.text)]
        seen: set[str] = set()
        while todo:
            url = todo.pop()
            if url in seen or not url.startswith(base):
                continue
            seen.add(url)
            r = httpx.get(url, timeout=10)
            assert r.status_code == 200, url
            if url.endswith(".js") and "/vendor/" not in url:
                todo += [urljoin(url, m) for m in re.findall(r'(?:from\s+|import\(\s*)"(\.{1,2}/[^"]+)"', r.text)]
        assert {f"{base}/app.js", f"{base}/style.css", f"{base}/vendor/plotly.min.js", f"{base}/pages/athlete.js"} <= seen
        assert (installed["cwd"] / "team.db").exists()
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    assert str(ROOT / "frontend") not in out
