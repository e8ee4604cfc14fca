"""The command line with two files of different rows: ``throwlab simulate --independent-drops`` writes each
sensor's own file, ``throwlab analyze`` puts them on one clock; a sensor that stopped mid-session exits 2."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

CMD = [sys.executable, "-m", "throwlab"]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CMD, *args], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def bundle(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "drops.zip"
    r = run("simulate", str(out), "--throws", "2", "--fs", "500", "--seed", "4", "--drop-bursts", "25",
            "--independent-drops", "--uncalibrated")
    assert r.returncode == 0, r.stderr
    assert "independent drops: upper_arm.csv" in r.stdout
    return out


def rows(z: zipfile.ZipFile, name: str) -> int:
    return len(z.read(name).splitlines()) - 1


def test_independent_drops_are_analysed(bundle, tmp_path):
    with zipfile.ZipFile(bundle) as z:
        n_u, n_f = rows(z, "upper_arm.csv"), rows(z, "forearm.csv")
        truth = json.loads(z.read("truth.json"))
    assert n_u != n_f
    out = tmp_path / "res.json"
    r = run("analyze", str(bundle), "--json", str(out))
    assert r.returncode == 0, r.stderr
    assert "throwlab: warning: the sensors lost samples at different instants" in r.stderr
    res = json.loads(out.read_text())
    assert len(res["throws"]) == len(truth["throws"]) == 2
    for th, tr in zip(res["throws"], truth["throws"]):
        est = th["kinetics"]["peaks"]["elbow_extension_dps"]["value"]
        assert est == pytest.approx(tr["kinetics"]["peaks"]["elbow_extension_dps"]["value"], rel=0.03)


def test_a_sensor_that_stopped_mid_session_exits_2_naming_the_file(bundle, tmp_path):
    folder = tmp_path / "b"
    with zipfile.ZipFile(bundle) as z:
        z.extractall(folder)
    lines = (folder / "forearm.csv").read_text().splitlines()
    (folder / "forearm.csv").write_text("\n".join(lines[:1 + 15 * 500]) + "\n")   # the first 15 s only
    out = tmp_path / "res.json"
    r = run("analyze", str(folder), "--json", str(out))
    assert r.returncode == 2
    assert f"throwlab: error: forearm.csv, line {1 + 15 * 500}" in r.stderr
    assert "stopped mid-session" in r.stderr and "upper_arm.csv goes on to" in r.stderr
    assert not out.exists()
