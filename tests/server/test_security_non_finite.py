"""Security audit (issue 12, item 2) through the real server and the CLI: nothing non-finite gets in, every
output is strict JSON.

Before: a session.json with a segment mass of 1e308 uploaded with 202 and its throws held Infinity/NaN (the
API served them as invalid JSON, ``--json`` wrote ``NaN``), the CLI printed ``nan`` with the verdict "ok". Now:

- implausible body numbers (session.json, the athlete record) answer 422 naming the field, nothing stored;
- a JSON body with a bare ``NaN`` / ``Infinity`` token (Python's parser takes them; JSON has none) answers 422,
  so no flag rule, placement or calibration fit can hold one;
- every JSON answer of the API — each GET of the OpenAPI document, with real ids — parses as strict JSON;
- if an analysis ever produced a non-finite value, the job fails naming where, and the CLI exits 2 writing
  nothing, instead of storing or printing it.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import re
import subprocess
import sys
from datetime import date

import pytest

from .conftest import PASSWORD, Api, make_users, raw_file_count, zip_bytes


def strict(text: str | bytes):
    def refuse(token):
        raise AssertionError(f"{token} is not JSON")
    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def ctx(server, admin, bundles):
    team = admin.ok("POST", "/teams", 201, json={"name": "Finite"})
    ids = make_users(admin, team["id"], "fin")
    coach = Api(server, "fin-coach@test", PASSWORD)
    files = bundles(250.0, 1, 81)
    up = coach.upload_zip(ids["athlete"], zip_bytes(files))
    assert up.status_code == 202, up.text
    assert coach.wait_job(up.json()["job"]["id"])["status"] == "done"
    sid = up.json()["session"]["id"]
    throw = coach.ok("GET", "/throws", params={"session_id": sid})["items"][0]
    sensor = coach.ok("POST", "/sensors", 201, json={"team_id": team["id"], "serial": "FIN-1"})
    setup = coach.ok("POST", "/setups", 201, json={"athlete_id": ids["athlete"], "date": date.today().isoformat(),
                                                   "upper_arm_sensor_id": sensor["id"]})
    flag = coach.ok("POST", "/flags", 201, json={"throw_id": throw["id"], "note": "check"})
    token = admin.ok("GET", "/auth/tokens")["items"][0]
    return {"server": server, "admin": admin, "coach": coach, "files": files,
            "ids": {"team_id": team["id"], "athlete_id": ids["athlete"], "user_id": ids["coach"],
                    "session_id": sid, "job_id": up.json()["job"]["id"], "throw_id": throw["id"],
                    "sensor_id": sensor["id"], "setup_id": setup["id"], "flag_id": flag["id"],
                    "token_id": token["id"]}}


def _counts(c) -> tuple[int, int, int]:
    a = c["admin"]
    return (a.ok("GET", "/sessions")["total"], a.ok("GET", "/jobs")["total"], raw_file_count(c["server"]))


def _session_json(**segment) -> bytes:
    athlete = {"body_mass_kg": 80, "upper_arm": {"mass_kg": 2.2}}
    athlete["upper_arm"].update(segment)
    return json.dumps({"athlete": athlete}).encode()


@pytest.mark.parametrize("segment, field", [
    ({"mass_kg": 1e308}, "athlete.upper_arm.mass_kg"),
    ({"inertia_com_kgm2": [1e308, 1e308, 1e308]}, "athlete.upper_arm.inertia_com_kgm2"),
    ({"sensor_position_m": [0, 1e308, 0]}, "athlete.upper_arm.sensor_position_m"),
])
def test_an_implausible_session_json_number_answers_422_naming_the_field(ctx, segment, field):
    before = _counts(ctx)
    files = dict(ctx["files"], **{"session.json": _session_json(**segment)})
    r = ctx["coach"].upload_zip(ctx["ids"]["athlete_id"], zip_bytes(files))
    assert r.status_code == 422, r.text
    assert (r.json()["file"], r.json()["field"]) == ("session.json", field), r.text
    assert _counts(ctx) == before


def test_an_implausible_athlete_record_answers_422(ctx):
    body = {"team_id": ctx["ids"]["team_id"], "name": "heavy", "forearm": {"mass_kg": 1e308}}
    r = ctx["coach"].post("/athletes", json=body)
    assert r.status_code == 422 and r.json()["field"] == "athlete.forearm.mass_kg", r.text
    body = {"team_id": ctx["ids"]["team_id"], "name": "heavy", "upper_arm": {"inertia_com_kgm2": [9, 9, 9]}}
    assert ctx["coach"].post("/athletes", json=body).status_code == 422


@pytest.mark.parametrize("method, path, text", [
    ("PATCH", "/teams/{team_id}", '{"varus_limit_nm": NaN}'),
    ("PATCH", "/teams/{team_id}", '{"varus_baseline_pct": -Infinity}'),
    ("POST", "/setups", '{"athlete_id": {athlete_id}, "date": "2026-01-02", "placement": {"strap": [1, Infinity]}}'),
    ("POST", "/sensors/{sensor_id}/calibrations", '{"gyroscope": {"offset_dps": [0, 0, 0]}, "fit": {"r": NaN}}'),
    ("POST", "/athletes", '{"team_id": {team_id}, "name": "n", "body_mass_kg": NaN}'),
])
def test_a_json_body_with_nan_or_infinity_answers_422(ctx, method, path, text):
    for k, v in ctx["ids"].items():
        path, text = path.replace("{" + k + "}", str(v)), text.replace("{" + k + "}", str(v))
    before = ctx["admin"].ok("GET", f"/teams/{ctx['ids']['team_id']}")
    r = ctx["coach"].request(method, path, content=text.encode(), headers={"Content-Type": "application/json"})
    assert r.status_code == 422, r.text
    assert "not a JSON number" in json.dumps(r.json())
    assert ctx["admin"].ok("GET", f"/teams/{ctx['ids']['team_id']}") == before


def test_nan_as_text_is_just_text(ctx):
    r = ctx["coach"].request("PATCH", f"/teams/{ctx['ids']['team_id']}", json={"name": "Finite NaN Infinity"})
    assert r.status_code == 200 and r.json()["name"] == "Finite NaN Infinity", r.text


def _json_gets(spec: dict):
    for path, item in spec["paths"].items():
        op = item.get("get")
        if op is None:
            continue
        content = op.get("responses", {}).get("200", {}).get("content", {})
        if content and "application/json" not in content:
            continue   # the 3-D scene, the live events stream
        yield path, op


def test_every_json_answer_is_strict_json(ctx):
    """Every GET of the OpenAPI document (ids of real objects filled in) answers strict JSON — the throw's full
    result and the session's analysis included."""
    admin = ctx["admin"]
    spec = admin.client.get(ctx["server"].url + "/openapi.json").json()
    checked = 0
    for path, op in _json_gets(spec):
        url = path.replace("/api/v1", "", 1)
        for k, v in ctx["ids"].items():
            url = url.replace("{" + k + "}", str(v))
        if "{" in url:
            url = re.sub(r"\{name(:path)?\}", "session.json", url)
        if "{" in url or "/live/" in url:
            continue
        r = admin.get(url)
        if r.headers.get("content-type", "").startswith("application/json"):
            strict(r.content)
            checked += 1
    assert checked >= 25, checked
    full = strict(admin.get(f"/throws/{ctx['ids']['throw_id']}").content)
    assert full["result"]["kinetics"]["peaks"]


def test_a_non_finite_analysis_fails_its_job_naming_where(tmp_path, monkeypatch, bundles):
    """Should the analysis ever produce NaN, the job fails with a clear reason instead of storing it."""
    from throwlab.formats import results_json
    from throwlab.jobs import worker
    from throwlab.motion.errors import AnalysisError
    from throwlab.store.raw import LocalRawStore

    real = results_json.session_to_dict

    def with_nan(res, *args):
        doc = real(res, *args)
        doc["throws"][0]["kinetics"]["peaks"]["elbow_varus_torque_nm"]["value"] = float("nan")
        return doc

    monkeypatch.setattr(results_json, "session_to_dict", with_nan)
    raw = LocalRawStore(tmp_path / "raw")
    stored = {n: raw.put(c) for n, c in bundles(250.0, 1, 81).items()}
    with pytest.raises(AnalysisError, match=r"not a finite number .* at throws\[0\]\.kinetics\.peaks\."
                                            r"elbow_varus_torque_nm\.value"):
        worker.run_analysis(None, stored, None, raw_config=raw.config)


def test_the_cli_refuses_an_implausible_session_json_with_exit_2(tmp_path, ctx):
    bundle = tmp_path / "heavy.zip"
    bundle.write_bytes(zip_bytes(dict(ctx["files"], **{"session.json": _session_json(mass_kg=1e308)})))
    out = tmp_path / "out.json"
    r = subprocess.run([sys.executable, "-m", "throwlab", "analyze", str(bundle), "--json", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert 'session.json, field "athlete.upper_arm.mass_kg"' in r.stderr and not out.exists()
    assert "nan" not in r.stdout


def test_the_cli_never_prints_or_writes_a_non_finite_result(tmp_path, ctx, monkeypatch, capsys):
    """A NaN in a result (injected): exit 2 naming where, no table of nan, no JSON file."""
    from throwlab import cli
    from throwlab.motion import pipeline

    real = pipeline.analyze_session

    def with_nan(*args, **kwargs):
        res = real(*args, **kwargs)
        th = res.throws[0]
        peaks = dict(th.peaks)
        peaks["elbow_varus_torque_nm"] = dataclasses.replace(peaks["elbow_varus_torque_nm"], value=float("nan"))
        return dataclasses.replace(res, throws=(dataclasses.replace(th, peaks=peaks), *res.throws[1:]))

    monkeypatch.setattr(pipeline, "analyze_session", with_nan)
    bundle = tmp_path / "b.zip"
    bundle.write_bytes(zip_bytes(copy.deepcopy(ctx["files"])))
    for extra in ([], ["--json", str(tmp_path / "out.json")]):
        code = cli.main(["analyze", str(bundle), "--quiet", *extra])
        captured = capsys.readouterr()
        err, printed = captured.err, captured.out
        assert code == 2, err
        assert "not a finite number" in err and "throws[0]" in err and "elbow_varus_torque_nm" in err, err
        assert "nan" not in printed
    assert not (tmp_path / "out.json").exists()
