"""Security audit (issue 12, item 12, parts 2 and 3): a dashboard route outside the scope, and the error shape.

Before: ``GET /dashboard/sessions/{other}/throws`` answered 200 ``[]`` for a session of another team (or one
that does not exist) where the scope rules say 404; 422 bodies had a string ``detail`` from the services and
an array from FastAPI's validation, while the OpenAPI document declared only the array. Now every dashboard
route answers 404 outside the scope, and every error answer is one shape — ``{"detail": str, "errors"?:
[{loc, msg, type}], ...}`` (api/errors.py, docs/api_errors.md) — which the OpenAPI document declares for every
operation's error answers; these tests check real answers of each kind against that declared schema.
"""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import jsonschema_rs
import pytest

from .conftest import ADMIN_EMAIL, API, PASSWORD, Api, make_users, zip_bytes

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def world(server, admin, bundles):
    ta = admin.ok("POST", "/teams", 201, json={"name": "Scope A"})["id"]
    tb = admin.ok("POST", "/teams", 201, json={"name": "Scope B"})["id"]
    a, b = make_users(admin, ta, "sca"), make_users(admin, tb, "scb")
    coach_a, coach_b = Api(server, "sca-coach@test", PASSWORD), Api(server, "scb-coach@test", PASSWORD)
    up = coach_b.upload_zip(b["athlete"], zip_bytes(bundles(250.0, 1, 91)))
    assert up.status_code == 202, up.text
    assert coach_b.wait_job(up.json()["job"]["id"])["status"] == "done"
    sid = up.json()["session"]["id"]
    tid = coach_b.ok("GET", "/throws", params={"session_id": sid})["items"][0]["id"]
    player_b = Api(server, "scb-player@test", PASSWORD)
    return {"server": server, "admin": admin, "coach_a": coach_a, "coach_b": coach_b, "player_a":
            Api(server, "sca-player@test", PASSWORD), "player_b": player_b, "session": sid, "throw": tid,
            "athlete_a": a["athlete"]}


def test_dashboard_routes_answer_404_outside_the_scope(world):
    sid, tid = world["session"], world["throw"]
    paths = [f"/dashboard/sessions/{sid}/throws", f"/dashboard/throws/{tid}", f"/dashboard/throws/{tid}/scene.viser"]
    for who in ("coach_a", "player_a"):
        for p in paths:
            r = world[who].get(p)
            assert r.status_code == 404, (who, p, r.status_code, r.text[:200])
            assert "not found" in r.json()["detail"]
    for who in ("coach_b", "player_b", "admin"):
        for p in paths:
            assert world[who].get(p).status_code == 200, (who, p)
    assert len(world["coach_b"].ok("GET", paths[0])) == 1
    r = world["admin"].get("/dashboard/sessions/987654321/throws")   # no such session, even for an admin
    assert r.status_code == 404, r.text
    # the lists only hold what the user sees
    assert world["coach_a"].ok("GET", "/dashboard/roster") and all(
        row["id"] != world["session"] for row in world["coach_a"].ok("GET", "/dashboard/flags"))
    assert {row["id"] for row in world["player_a"].ok("GET", "/dashboard/roster")} == {world["athlete_a"]}


def _validator(server) -> object:
    spec = httpx.get(server.url + "/openapi.json").json()
    return spec, jsonschema_rs.validator_for({"$ref": "#/components/schemas/ErrorBody",
                                              "components": spec["components"]})


def test_the_openapi_document_declares_one_error_shape(world):
    spec, _ = _validator(world["server"])
    text = json.dumps(spec)
    assert "HTTPValidationError" not in text and '"ValidationError"' not in text
    body = spec["components"]["schemas"]["ErrorBody"]
    assert body["properties"]["detail"]["type"] == "string" and body["required"] == ["detail"]
    for path, ops in spec["paths"].items():
        for method, op in ops.items():
            codes = [c for c in op["responses"] if c[0] in "45"]
            assert "4XX" in codes, (method, path)
            if op.get("parameters") or op.get("requestBody"):
                assert "422" in codes, (method, path)
            for c in codes:
                assert op["responses"][c]["content"]["application/json"]["schema"] == {
                    "$ref": "#/components/schemas/ErrorBody"}, (method, path, c)
    assert (ROOT / "docs" / "api_errors.md").is_file()


def test_every_kind_of_error_answer_has_the_declared_shape(world):
    server, coach, admin = world["server"], world["coach_a"], world["admin"]
    anon = httpx.Client(base_url=server.url + API, timeout=30)
    answers = {
        "schema 422 (body)": coach.post("/teams", json={"name": ""}),
        "schema 422 (missing body)": coach.post("/teams"),
        "schema 422 (query)": coach.get("/throws", params={"limit": 100000, "sort": "password_hash"}),
        "schema 422 (path)": coach.get("/sessions/abc"),
        "schema 422 (not JSON)": coach.post("/teams", content=b"{not json", headers={"Content-Type": "application/json"}),
        "NaN 422": coach.post("/teams", content=b'{"name": "x", "varus_limit_nm": NaN}',
                              headers={"Content-Type": "application/json"}),
        "service 422": admin.post("/users", json={"email": "e@test", "role": "coach", "password": "password"}),
        "service 422 (upload)": coach.upload_files(world["athlete_a"], {"upper_arm.csv": b"nope\n"}),
        "401": anon.get("/auth/me"),
        "401 (login)": anon.post("/auth/login", json={"email": ADMIN_EMAIL, "password": "wrong-wrong"}),
        "403": coach.post("/users", json={"email": "e@test", "role": "coach", "password": PASSWORD}),
        "404 (service)": coach.get("/sessions/987654321"),
        "404 (route)": coach.get("/no/such/thing"),
        "405": coach.request("PUT", "/auth/me"),
        "409": admin.post("/users", json={"email": "sca-coach@test", "role": "coach", "password": PASSWORD}),
        "413": coach.post("/sessions", content=b"x" * (9 * 1024 * 1024), headers={"Content-Type": "application/zip"}),
    }
    _, validator = _validator(server)
    for what, r in answers.items():
        assert 400 <= r.status_code < 500, (what, r.status_code, r.text[:300])
        body = r.json()
        errors = list(validator.iter_errors(body))
        assert not errors, (what, body, [str(e) for e in errors])
        assert isinstance(body["detail"], str) and body["detail"], (what, body)
        if what.startswith("schema 422"):
            assert r.status_code == 422 and body["errors"], (what, body)
            assert all("input" not in e for e in body["errors"])      # inputs are never echoed
    assert "limit (query)" in answers["schema 422 (query)"].json()["detail"]
    assert answers["schema 422 (path)"].json()["errors"][0]["loc"] == ["path", "session_id"]
    assert "most common" in answers["service 422"].json()["detail"]


def test_values_the_schema_does_not_allow_are_refused(world):
    """The fuzzer's negative_data_rejection findings in the throws and flags schemas: a date is YYYY-MM-DD (not
    0, read as 1970-01-01 before), and a flag's ``resolved`` is a JSON boolean (not 0)."""
    coach = world["coach_b"]
    r = coach.get("/throws", params={"date_to": "0"})
    assert r.status_code == 422 and "YYYY-MM-DD" in r.json()["detail"], r.text
    assert coach.get("/throws", params={"date_to": "2030-01-01"}).status_code == 200
    flag = coach.ok("POST", "/flags", 201, json={"throw_id": world["throw"], "note": "strict"})
    r = coach.patch(f"/flags/{flag['id']}", json={"resolved": 0})
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["body", "resolved"], r.text
    assert coach.patch(f"/flags/{flag['id']}", json={"resolved": True}).status_code == 200


def test_flag_rules_take_numbers_only(world):
    """The fuzzer's negative-data check: ``true`` was taken as a varus limit of 1 N·m (and 1e300 as a limit no
    throw reaches); now 422 in the common shape, and a number still works."""
    admin = world["admin"]
    team = admin.ok("POST", "/teams", 201, json={"name": "Rules"})["id"]
    for bad in (True, "60", 1e300):
        r = admin.client.request("PATCH", f"/teams/{team}", json={"varus_limit_nm": bad})
        assert r.status_code == 422 and isinstance(r.json()["detail"], str), (bad, r.text)
        r = admin.client.request("POST", "/teams", json={"name": "x", "varus_baseline_pct": bad})
        assert r.status_code == 422, (bad, r.text)
    assert admin.ok("PATCH", f"/teams/{team}", 200, json={"varus_limit_nm": 72})["varus_limit_nm"] == 72.0
