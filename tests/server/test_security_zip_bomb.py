"""Security audit (issue 12, item 1): a zip bomb costs the server and the CLI bounded memory.

The audit's bomb — 859 KB expanding to 256 MiB — pushed a worker to 3.1 GB. Through a real uvicorn server
(its own, so its processes' peak RSS, ``VmHWM`` in /proc, says what this upload cost) and through
``throwlab analyze`` (its peak RSS from ``wait4``):

- a bomb under the size limits (200 MiB of bad lines after one good row) is refused at line 3, 422 / exit 2
  naming ``upper_arm.csv``, and neither the worker nor the server grows by more than 64 MiB (before: the same
  bundle took the worker from ~150 MB to ~2.2 GB);
- a member declaring more than the per-file limit is refused from the zip's directory (its data is damaged
  here, so reading it would say so: the answer is about its size);
- the server's own limits (``THROWLAB_MAX_UNPACKED_MB``) reach the worker that checks the upload;
- nothing of a refused upload is stored: no session, no job, no raw file.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ..zip_bombs import MiB, set_declared_size, write_bomb
from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, PASSWORD, Api, ServerProcess, make_users, raw_file_count

GROWTH_LIMIT_MIB = 64


def vm_hwm_mib(pid: int) -> float:
    """A process's peak resident set size so far (``VmHWM`` in /proc/<pid>/status), MiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmHWM for {pid}")


@pytest.fixture(scope="module")
def bombs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bombs")
    over = write_bomb(d / "declared-300.zip", 2)
    set_declared_size(over, "upper_arm.csv", 300 * MiB)
    both = write_bomb(d / "two-250.zip", 2)
    set_declared_size(both, "upper_arm.csv", 250 * MiB)
    set_declared_size(both, "forearm.csv", 250 * MiB)
    return {"under": write_bomb(d / "bomb.zip", 200), "over": over, "total": both}


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """A server of its own (default per-file limit, 400 MB in total), so its peak RSS is this module's."""
    s = ServerProcess(tmp_path_factory.mktemp("bomb-server"), THROWLAB_MAX_UPLOAD_MB="8",
                      THROWLAB_MAX_UNPACKED_MB="400").start()
    admin = Api(s, ADMIN_EMAIL, ADMIN_PASSWORD)
    team = admin.ok("POST", "/teams", 201, json={"name": "Bombs"})
    ids = make_users(admin, team["id"], "bomb")
    yield {"server": s, "coach": Api(s, "bomb-coach@test", PASSWORD), "athlete": ids["athlete"]}
    s.stop()


def _stored(c) -> tuple[int, int, int]:
    coach = c["coach"]
    return (coach.ok("GET", "/sessions")["total"], coach.ok("GET", "/jobs")["total"], raw_file_count(c["server"]))


def test_the_zip_bomb_is_refused_at_line_3_and_the_worker_stays_small(fresh, bombs):
    server = fresh["server"]
    workers = server.children()
    assert len(workers) >= 2, workers   # THROWLAB_WORKERS=1: one analysis process + one for upload checks
    before = {pid: vm_hwm_mib(pid) for pid in [server.proc.pid, *workers]}
    stored = _stored(fresh)
    r = fresh["coach"].upload_zip(fresh["athlete"], bombs["under"].read_bytes(), name="bomb.zip")
    assert r.status_code == 422, r.text
    body = r.json()
    assert (body["file"], body["line"]) == ("upper_arm.csv", 3), body
    assert "this row has 1 value but the header has 10 columns" in body["detail"]
    growth = {pid: vm_hwm_mib(pid) - mib for pid, mib in before.items()}
    assert max(growth.values()) < GROWTH_LIMIT_MIB, \
        f"peak RSS growth per process (MiB): {growth}; before: {before} (before the fix: ~2000 MiB)"
    assert _stored(fresh) == stored


def test_a_member_declared_over_the_limit_is_refused_from_the_directory(fresh, bombs):
    stored = _stored(fresh)
    r = fresh["coach"].upload_zip(fresh["athlete"], bombs["over"].read_bytes(), name="big.zip")
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["file"] == "upper_arm.csv"
    assert "unpacks to 300.0 MB, more than the limit of 256 MB per file" in body["detail"], body
    assert _stored(fresh) == stored


def test_the_servers_own_total_limit_reaches_the_worker(fresh, bombs):
    """Two members of 250 MB each: under the per-file limit, over this server's 400 MB in total."""
    stored = _stored(fresh)
    r = fresh["coach"].upload_zip(fresh["athlete"], bombs["total"].read_bytes(), name="two.zip")
    assert r.status_code == 422, r.text
    assert "two.zip: the bundle unpacks to 500 MB, more than the limit of 400 MB" in r.json()["detail"], r.text
    assert _stored(fresh) == stored


#: ``throwlab`` run as ``python -m throwlab`` does, printing its own peak RSS (VmHWM) to stderr at exit. (Its
#: ru_maxrss would not do: Linux carries the parent's peak at the fork over to the child, and the parent here,
#: pytest, may be larger than any bomb.)
THROWLAB_WITH_PEAK = """
import atexit, sys
def _peak():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            print("PEAK_KB", line.split()[1], file=sys.stderr)
atexit.register(_peak)
if sys.argv[1:] == ["--imports-only"]:
    import throwlab.cli, throwlab.formats.bundle, throwlab.formats.results_json, throwlab.motion.pipeline
    sys.exit(0)
from throwlab.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _peak(*args: str) -> tuple[int, str, float]:
    """Run the throwlab command with ``args``; (exit code, stderr, its peak RSS in MiB)."""
    r = subprocess.run([sys.executable, "-c", THROWLAB_WITH_PEAK, *args], capture_output=True, text=True,
                       timeout=300)
    return r.returncode, r.stderr, int(r.stderr.rsplit("PEAK_KB", 1)[1].split()[0]) / 1024


def test_throwlab_analyze_refuses_the_bomb_with_exit_2_in_bounded_memory(bombs):
    code, _, baseline = _peak("--imports-only")
    assert code == 0
    code, err, peak = _peak("analyze", str(bombs["under"]), "--quiet")
    assert code == 2, err
    assert "throwlab: error: upper_arm.csv, line 3: this row has 1 value" in err, err
    assert "Traceback" not in err
    assert peak - baseline < GROWTH_LIMIT_MIB, f"{peak:.0f} MiB peak, {baseline:.0f} MiB for the imports alone"
    code, err, _ = _peak("analyze", str(bombs["over"]), "--quiet")
    assert code == 2 and "upper_arm.csv: unpacks to 300.0 MB, more than the limit of 256 MB" in err, err
