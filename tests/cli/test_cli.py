"""Layer 6 for the command line: real processes, real files, a real pseudo-terminal for progress."""

from __future__ import annotations

import json
import os
import pty
import re
import select
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import httpx
import numpy as np
import pytest

import throwlab
from tests.server.conftest import API, free_port, wait_healthy

CMD = [sys.executable, "-m", "throwlab"]


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*CMD, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def bundle(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "session.zip"
    r = run("simulate", str(out), "--throws", "2", "--fs", "500", "--seed", "3")
    assert r.returncode == 0, r.stderr
    return out


def test_simulate_then_analyze_gives_the_contract_and_the_truths_throws(bundle, tmp_path):
    out = tmp_path / "res.json"
    r = run("analyze", str(bundle), "--json", str(out))
    assert r.returncode == 0, r.stderr
    assert "2 throw(s) found" in r.stdout
    assert "\033[" not in r.stderr  # piped: no progress line
    res = json.loads(out.read_text())
    truth = json.loads(zipfile.ZipFile(bundle).read("truth.json"))
    assert set(res) >= {"sample_rate_hz", "alignment", "throws"}
    assert res["sample_rate_hz"] == pytest.approx(500.0)
    assert len(res["throws"]) == len(truth["throws"]) == 2
    for th, tr in zip(res["throws"], truth["throws"]):
        assert set(th) >= {"index", "start_s", "end_s", "time_s", "rotations_dps", "timing", "trajectory_m",
                           "kinetics", "quality"}
        assert set(th["rotations_dps"]) == {"upper_arm_in_ex", "elbow_fx_es", "forearm_pn_sn"}
        assert set(th["timing"]) == {"upper_arm_internal_rotation", "elbow_extension", "forearm_pronation"}
        n = len(th["time_s"])
        assert all(len(v) == n for v in th["rotations_dps"].values())
        assert np.asarray(th["trajectory_m"]["wrist"]).shape == (n, 3)
        for k, lobe in th["timing"].items():
            assert lobe["peak_dps"] == pytest.approx(tr["timing"][k]["peak_dps"], rel=0.02)
        R = np.asarray(res["alignment"]["forearm"]["R_seg_imu"])
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-6)


def test_progress_shows_on_a_terminal(bundle):
    main, sub = pty.openpty()
    proc = subprocess.Popen([*CMD, "analyze", str(bundle)], stdin=sub, stdout=sub, stderr=sub)
    os.close(sub)
    chunks = []
    while True:
        ready, _, _ = select.select([main], [], [], 60)
        if not ready:
            break
        try:
            data = os.read(main, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=60)
    os.close(main)
    text = b"".join(chunks).decode(errors="replace")
    assert proc.returncode == 0
    assert "%]" in text and "analysed in" in text
    assert "2 throw(s) found" in text


def test_missing_sensor_file_exits_2_and_writes_nothing(tmp_path, bundle):
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(bundle) as src, zipfile.ZipFile(bad, "w") as dst:
        for name in src.namelist():
            if name != "forearm.csv":
                dst.writestr(name, src.read(name))
    out = tmp_path / "res.json"
    r = run("analyze", str(bad), "--json", str(out))
    assert r.returncode == 2
    assert "forearm.csv" in r.stderr
    assert not out.exists()


def test_malformed_csv_exits_2_naming_file_and_line(tmp_path, bundle):
    folder = tmp_path / "b"
    folder.mkdir()
    with zipfile.ZipFile(bundle) as z:
        z.extractall(folder)
    lines = (folder / "upper_arm.csv").read_text().splitlines()
    lines[41] = lines[41].replace(",", ",abc,", 1)
    (folder / "upper_arm.csv").write_text("\n".join(lines) + "\n")
    r = run("analyze", str(folder))
    assert r.returncode == 2
    assert "upper_arm.csv" in r.stderr and "42" in r.stderr


def test_a_recording_without_the_protocol_exits_2_with_what_is_missing(tmp_path, bundle):
    folder = tmp_path / "b"
    folder.mkdir()
    with zipfile.ZipFile(bundle) as z:
        z.extractall(folder)
    for name in ("upper_arm.csv", "forearm.csv"):
        lines = (folder / name).read_text().splitlines()
        (folder / name).write_text("\n".join([lines[0], *lines[1 + 20 * 500:]]) + "\n")  # cut the first 20 s
    r = run("analyze", str(folder))
    assert r.returncode == 2
    assert "alignment" in r.stderr


def test_the_command_starts_without_importing_numpy():
    code = "import sys, throwlab.cli; print('numpy' in sys.modules, 'scipy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]
    r = run("--help")
    assert r.returncode == 0 and "analyze" in r.stdout and "simulate" in r.stdout


def test_bad_options_exit_2(tmp_path, bundle):
    assert run("analyze", str(bundle), "--elbow-weight", "3").returncode == 2
    assert run("simulate", str(tmp_path / "x.zip"), "--fs", "10").returncode == 2
    assert run("analyze", str(tmp_path / "does-not-exist.zip")).returncode == 2


def test_an_uncalibrated_bundle_is_calibrated_by_its_calibration_json(tmp_path):
    """Raw sensors (±3 % scale, offsets, soft iron) + their calibration.json give the clean session's
    results; the same raw files without it are flagged, never reported as if fine (a warning: the stills' field
    estimate takes out the accelerometers' offsets, so the loads stay within ~6 %; the scale errors remain)."""
    clean, raw = tmp_path / "clean.zip", tmp_path / "raw.zip"
    for out, extra in ((clean, []), (raw, ["--uncalibrated"])):
        assert run("simulate", str(out), "--throws", "1", "--fs", "500", "--seed", "8", *extra).returncode == 0
    results = {}
    for name, bundle in (("clean", clean), ("raw", raw)):
        out = tmp_path / f"{name}.json"
        assert run("analyze", str(bundle), "--json", str(out)).returncode == 0
        results[name] = json.loads(out.read_text())["throws"][0]
    for key in ("elbow_varus_torque_nm", "upper_arm_internal_rotation_dps", "elbow_extension_dps"):
        assert results["raw"]["kinetics"]["peaks"][key]["value"] == pytest.approx(
            results["clean"]["kinetics"]["peaks"][key]["value"], rel=0.01)
    folder = tmp_path / "nocal"
    folder.mkdir()
    with zipfile.ZipFile(raw) as z:
        z.extractall(folder)
    (folder / "calibration.json").unlink()
    out = tmp_path / "nocal.json"
    assert run("analyze", str(folder), "--json", str(out)).returncode == 0
    nocal = json.loads(out.read_text())
    assert nocal["throws"][0]["quality"]["verdict"] in ("warn", "bad")
    assert all(b["applied"] and np.linalg.norm(b["bias_mps2"]) > 0.2 for b in nocal["accelerometer_bias"].values())


def test_json_to_stdout_write_failures_and_logging_options(bundle, tmp_path):
    """CLI conventions (issue 13.4): ``--json -`` is the results alone on stdout (the table on stderr); a path
    that cannot be written is an exit-2 message naming it, not a traceback; a log level that does not exist
    is exit 2."""
    r = run("analyze", str(bundle), "--json", "-", "--quiet")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["throws"] and "quality" in r.stderr and not (tmp_path / "-").exists()
    r = run("analyze", str(bundle), "--json", str(tmp_path / "no" / "such" / "x.json"), "--quiet")
    assert r.returncode == 2 and "cannot write the results there" in r.stderr and "Traceback" not in r.stderr
    r = run("--log-level", "loud", "analyze", str(bundle))
    assert r.returncode == 2 and "log level 'loud'" in r.stderr
    r = run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"throwlab {throwlab.__version__}" != "throwlab 0+unknown"


def test_simulate_draws_a_new_seed_each_time_and_prints_it(tmp_path):
    seeds = []
    for name in ("a", "b"):
        r = run("simulate", str(tmp_path / name), "--throws", "0", "--fs", "100")
        assert r.returncode == 0, r.stderr
        seeds.append(int(re.search(r"seed (\d+)", r.stdout).group(1)))
    assert seeds[0] != seeds[1]
    again = run("simulate", str(tmp_path / "c"), "--throws", "0", "--fs", "100", "--seed", str(seeds[0]))
    assert (tmp_path / "c" / "upper_arm.csv").read_bytes() == (tmp_path / "a" / "upper_arm.csv").read_bytes()
    assert again.returncode == 0
    assert (tmp_path / "b" / "upper_arm.csv").read_bytes() != (tmp_path / "a" / "upper_arm.csv").read_bytes()


def test_ctrl_c_exits_130_without_a_traceback(monkeypatch, capsys):
    from throwlab import cli

    def interrupted(args):
        raise KeyboardInterrupt

    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda: _with_func(parser(), interrupted))
    assert cli.main(["simulate", "x"]) == 130
    assert "interrupted" in capsys.readouterr().err


def _with_func(parser, func):
    real = parser.parse_args
    parser.parse_args = lambda argv=None: (lambda a: (setattr(a, "func", func), a)[1])(real(argv))
    return parser


def test_json_logs_from_the_server(tmp_path):
    """THROWLAB_LOG_FORMAT=json: every line the server logs is one JSON object (uvicorn's start-up included)."""
    port = free_port()
    env = {**os.environ, "THROWLAB_LOG_FORMAT": "json", "THROWLAB_ADMIN_PASSWORD": "", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([*CMD, "--log-level", "info", "serve", "--db", str(tmp_path / "t.db"), "--port",
                             str(port)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_healthy(f"http://127.0.0.1:{port}", proc, 90, "the server")
        assert proc.poll() is None
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    records = [json.loads(line) for line in err.splitlines() if line.startswith("{")]
    assert any(r["logger"].startswith("uvicorn") and "running on" in r["message"].lower() for r in records), err
    assert all({"time", "level", "logger", "message"} <= set(r) for r in records)
    plain = [line for line in err.splitlines() if line.strip() and not line.startswith("{")]
    assert all(line.startswith("throwlab server:") or "first admin" in line for line in plain), plain


def test_token_creates_a_bearer_token_from_a_login(tmp_path):
    """``throwlab token EMAIL`` (issue 13.4): the token alone on stdout, usable at once; a wrong password is an
    exit-2 message; no password and no terminal says how to give one."""
    from tests.server.conftest import ADMIN_EMAIL, ADMIN_PASSWORD, ServerProcess

    server = ServerProcess(tmp_path / "srv").start()
    try:
        env = {**os.environ, "THROWLAB_PASSWORD": ADMIN_PASSWORD}
        r = subprocess.run([*CMD, "token", ADMIN_EMAIL, "--server", server.url, "--name", "nightly"], env=env,
                           capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
        assert r.returncode == 0, r.stderr
        token = r.stdout.strip()
        assert "\n" not in token and "expires" in r.stderr
        me = httpx.get(f"{server.url}{API}/auth/me", headers={"Authorization": f"Bearer {token}"}, timeout=10)
        assert me.status_code == 200 and me.json()["email"] == ADMIN_EMAIL
        bad = subprocess.run([*CMD, "token", ADMIN_EMAIL, "--server", server.url],
                             env={**env, "THROWLAB_PASSWORD": "not-the-password"}, capture_output=True, text=True,
                             timeout=60, stdin=subprocess.DEVNULL)
        assert bad.returncode == 2 and "login refused (401)" in bad.stderr
        none = subprocess.run([*CMD, "token", ADMIN_EMAIL, "--server", server.url],
                              env={k: v for k, v in env.items() if k != "THROWLAB_PASSWORD"}, capture_output=True,
                              text=True, timeout=60, stdin=subprocess.DEVNULL)
        assert none.returncode == 2 and "THROWLAB_PASSWORD" in none.stderr
    finally:
        server.stop()
