"""Through a real uvicorn on loopback and a real SQLite file: upload → job → throws, with the metrics and the
full results equal to ``throwlab analyze --json`` on the same bundle; duplicates; re-analysis; logins and tokens."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys

import httpx
import pytest

from throwlab.jobs.metrics import METRIC_COLUMNS, throw_metrics

from .conftest import API, PASSWORD, Api, make_users, zip_bytes


@pytest.fixture(scope="module")
def flow(server, admin):
    team = admin.ok("POST", "/teams", 201, json={"name": "Flow"})
    ids = make_users(admin, team["id"], "flow")
    coach = Api(server, "flow-coach@test", PASSWORD, mode="cookie")
    return {"team": team, "ids": ids, "coach": coach}


def reference(tmp_path, files: dict[str, bytes]) -> dict:
    """What ``throwlab analyze BUNDLE --json OUT`` writes for these files (the real command, run as a process)."""
    bundle, out = tmp_path / "ref.zip", tmp_path / "ref.json"
    bundle.write_bytes(zip_bytes(files))
    r = subprocess.run([sys.executable, "-m", "throwlab", "analyze", str(bundle), "--json", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(out.read_text())


def test_upload_job_throws_match_the_analysis_of_the_same_bundle(flow, bundles, tmp_path):
    coach, aid = flow["coach"], flow["ids"]["athlete"]
    files = bundles(500.0, 3, 21)
    r = coach.upload_zip(aid, zip_bytes(files), recorded_at="2024-06-03T17:30:00+02:00")
    assert r.status_code == 202, r.text
    up = r.json()
    assert up["session"]["status"] == "queued" and up["job"]["status"] == "queued"
    assert up["session"]["recorded_at"] == "2024-06-03T15:30:00Z"
    job = coach.wait_job(up["job"]["id"])
    assert job["status"] == "done" and job["percent"] == 100 and job["error"] is None, job
    sid = up["session"]["id"]
    ref = reference(tmp_path, files)
    assert len(ref["throws"]) == 3

    listed = coach.ok("GET", "/throws", params={"session_id": sid, "sort": "recorded_at"})
    assert listed["total"] == 3
    items = sorted(listed["items"], key=lambda t: t["index"])
    for item, th in zip(items, ref["throws"]):
        expected = throw_metrics(th)
        assert item["index"] == th["index"] and item["start_s"] == th["start_s"] and item["end_s"] == th["end_s"]
        for col in METRIC_COLUMNS:
            assert item[col] == pytest.approx(expected[col], rel=1e-12, abs=1e-9), col
        assert item["quality"] == th["quality"]["verdict"] and item["athlete_id"] == aid
        detail = coach.ok("GET", f"/throws/{item['id']}")
        assert detail["result"] == th  # the whole throw of the output contract, as analysed
        assert detail["throw"]["id"] == item["id"] and detail["flags"] == []

    session = coach.ok("GET", f"/sessions/{sid}")
    assert session["status"] == "analysed" and session["n_throws"] == 3
    assert session["analysis"] == {k: v for k, v in ref.items() if k != "throws"}
    assert {f["name"]: f["sha256"] for f in session["files"]} == \
        {n: hashlib.sha256(c).hexdigest() for n, c in files.items()}
    for name in ("upper_arm.csv", "session.json", "notes.txt"):
        raw = coach.get(f"/sessions/{sid}/files/{name}")
        assert raw.status_code == 200 and raw.content == files[name]

    page = coach.ok("GET", "/throws", params={"session_id": sid, "sort": "-peak_elbow_varus_torque_nm", "limit": 2})
    assert page["total"] == 3 and len(page["items"]) == 2
    varus = sorted((t["peak_elbow_varus_torque_nm"] for t in items), reverse=True)
    assert [t["peak_elbow_varus_torque_nm"] for t in page["items"]] == varus[:2]

    for bad in ({"min_varus": 50}, {"sort": "password_hash"}, {"limit": 100000}, {"quality": "great"}):
        r = coach.get("/throws", params=bad)
        assert r.status_code == 422, (bad, r.text)

    # the same files again, this time one by one: recognised by checksum, not analysed twice
    dup = coach.upload_files(aid, files)
    assert dup.status_code == 409 and dup.json()["session_id"] == sid, dup.text
    assert coach.ok("GET", "/jobs", params={"session_id": sid})["total"] == 1

    # re-analysis keeps the raw files, replaces the throws atomically, keeps a manual flag
    flag = coach.ok("POST", "/flags", 201, json={"throw_id": items[0]["id"], "note": "video shows a late arm"})
    re = coach.ok("POST", f"/sessions/{sid}/reanalyze", 202)
    assert coach.wait_job(re["id"])["status"] == "done"
    again = coach.ok("GET", "/throws", params={"session_id": sid})
    assert again["total"] == 3 and not {t["id"] for t in again["items"]} & {t["id"] for t in items}
    assert sorted(t["peak_elbow_varus_torque_nm"] for t in again["items"]) == sorted(varus)
    first = next(t for t in again["items"] if t["index"] == 0)
    assert coach.ok("GET", f"/flags/{flag['id']}")["throw_id"] == first["id"] and first["flagged"]
    assert coach.get(f"/sessions/{sid}/files/upper_arm.csv").content == files["upper_arm.csv"]


def test_a_player_uploads_for_themselves_and_a_bad_recording_fails_its_job(server, flow, bundles):
    player = Api(server, "flow-player@test", PASSWORD)
    r = player.post("/sessions", files={"bundle": ("mine.zip", zip_bytes(bundles(250.0, 1, 22)), "application/zip")})
    assert r.status_code == 202, r.text
    assert r.json()["session"]["athlete_id"] == flow["ids"]["athlete"]
    assert player.wait_job(r.json()["job"]["id"])["status"] == "done"
    # readable CSVs but no protocol (all still): the reader accepts it, the analysis explains what is missing
    files = bundles(250.0, 1, 23)
    head, *rows = files["upper_arm.csv"].decode().splitlines()
    still = {n: ("\n".join([head, *rows[:3000]]) + "\n").encode() for n in ("upper_arm.csv",)}
    fhead, *frows = files["forearm.csv"].decode().splitlines()
    still["forearm.csv"] = ("\n".join([fhead, *frows[:3000]]) + "\n").encode()
    r = player.upload_files(flow["ids"]["athlete"], still)
    assert r.status_code == 202, r.text
    job = player.wait_job(r.json()["job"]["id"])
    assert job["status"] == "failed" and "no alignment repetitions found" in job["error"], job
    assert job["attempts"] == 1  # a recording that cannot be analysed is not retried by itself
    assert player.ok("GET", f"/sessions/{r.json()['session']['id']}")["status"] == "failed"
    # a failed job can be retried (and fails the same way)
    again = player.ok("POST", f"/jobs/{job['id']}/retry", 202)
    assert again["status"] in ("queued", "running")
    assert player.wait_job(job["id"])["status"] == "failed"


def test_cookie_logins_need_the_csrf_token_and_bearer_tokens_can_be_revoked(server, flow):
    coach = flow["coach"]
    bare = httpx.Client(base_url=server.url + API, cookies=coach.client.cookies)
    r = bare.post("/flags", json={"throw_id": 1, "note": "x"})
    assert r.status_code == 403 and "CSRF" in r.json()["detail"]
    r = bare.post("/flags", json={"throw_id": 1, "note": "x"}, headers={"X-CSRF-Token": "0" * 64})
    assert r.status_code == 403
    assert bare.get("/auth/me").status_code == 200  # reading needs no CSRF token
    cookie = httpx.Client(base_url=server.url + API).post(
        "/auth/login", json={"email": "flow-coach@test", "password": PASSWORD}).headers.get_list("set-cookie")
    session_cookie = next(c for c in cookie if c.startswith("throwlab_session="))
    assert "HttpOnly" in session_cookie and "SameSite=lax" in session_cookie.replace("Lax", "lax")

    tok = coach.ok("POST", "/auth/tokens", 201, json={"name": "script"})
    script = httpx.Client(base_url=server.url + API, headers={"Authorization": f"Bearer {tok['token']}"})
    assert script.get("/auth/me").json()["email"] == "flow-coach@test"
    assert script.post("/teams/1/members/1").status_code in (403, 404, 405)  # no CSRF needed, role still checked
    coach.ok("DELETE", f"/auth/tokens/{tok['id']}")
    assert script.get("/auth/me").status_code == 401
    wrong = httpx.post(server.url + API + "/auth/login", json={"email": "flow-coach@test", "password": "nope-nope"})
    unknown = httpx.post(server.url + API + "/auth/login", json={"email": "nobody@test", "password": "nope-nope"})
    assert wrong.status_code == unknown.status_code == 401 and wrong.json() == unknown.json()
