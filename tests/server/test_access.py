"""Access rules, route by route, for each role, through the real server.

Two teams: A (coach, staff, player linked to athlete a1; athlete a2 without an account) and B (coach, player
linked to b1). Objects of another team — or another player — answer 404 (ids do not leak); visible objects
the role may not change answer 403.
"""

from __future__ import annotations

import itertools

import httpx
import pytest

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, API, PASSWORD, Api, zip_bytes

ROLES = ("admin", "coachA", "staffA", "playerA", "coachB", "playerB")
_serial = itertools.count()


@pytest.fixture(scope="module")
def world(server, admin, bundles):
    ta = admin.ok("POST", "/teams", 201, json={"name": "Access A"})["id"]
    tb = admin.ok("POST", "/teams", 201, json={"name": "Access B"})["id"]
    ids = {"teamA": ta, "teamB": tb}
    for name, role, team in (("coachA", "coach", ta), ("staffA", "staff", ta), ("playerA", "player", None),
                             ("coachB", "coach", tb), ("playerB", "player", None), ("spare", "coach", None)):
        ids[name] = admin.ok("POST", "/users", 201, json={"email": f"acc-{name}@test", "role": role,
                                                          "password": PASSWORD})["id"]
        if team:
            admin.ok("PUT", f"/teams/{team}/members/{ids[name]}", 204)
    ids["a1"] = admin.ok("POST", "/athletes", 201, json={"team_id": ta, "name": "acc a1", "user_id": ids["playerA"]})["id"]
    ids["a2"] = admin.ok("POST", "/athletes", 201, json={"team_id": ta, "name": "acc a2"})["id"]
    ids["b1"] = admin.ok("POST", "/athletes", 201, json={"team_id": tb, "name": "acc b1", "user_id": ids["playerB"]})["id"]
    for key, athlete, seed in (("sA1", "a1", 41), ("sA1r", "a1", 42), ("sB1", "b1", 43)):
        up = admin.upload_zip(ids[athlete], zip_bytes(bundles(250.0, 1, seed)))
        assert up.status_code == 202, up.text
        ids[key], ids["j" + key[1:]] = up.json()["session"]["id"], up.json()["job"]["id"]
    for key in ("sA1", "sA1r", "sB1"):
        assert admin.wait_job(ids["j" + key[1:]])["status"] == "done"
    ids["tA1"] = admin.ok("GET", "/throws", params={"session_id": ids["sA1"]})["items"][0]["id"]
    ids["tB1"] = admin.ok("GET", "/throws", params={"session_id": ids["sB1"]})["items"][0]["id"]
    ids["fA1"] = admin.ok("POST", "/flags", 201, json={"throw_id": ids["tA1"], "note": "a"})["id"]
    ids["fB1"] = admin.ok("POST", "/flags", 201, json={"throw_id": ids["tB1"], "note": "b"})["id"]
    ids["sensA"] = admin.ok("POST", "/sensors", 201, json={"team_id": ta, "serial": "ACC-A-1"})["id"]
    ids["sensB"] = admin.ok("POST", "/sensors", 201, json={"team_id": tb, "serial": "ACC-B-1"})["id"]
    ids["setA1"] = admin.ok("POST", "/setups", 201, json={"athlete_id": ids["a1"], "date": "2024-06-01"})["id"]
    clients = {"admin": admin}
    for name in ROLES[1:]:
        clients[name] = Api(server, f"acc-{name}@test", PASSWORD)
    no_forearm = zip_bytes({"upper_arm.csv": bundles(250.0, 1, 41)["upper_arm.csv"]})
    return {"ids": ids, "clients": clients, "no_forearm": no_forearm}


def _expect(spec: str) -> dict[str, set[int]]:
    """``"200 200 403 403 404 404"`` (admin coachA staffA playerA coachB playerB); ``a|b`` = either."""
    return {role: {int(x) for x in code.split("|")} for role, code in zip(ROLES, spec.split())}


# (case, method, path, body: None | dict | "upload:<athlete key>", expected per role)
MATRIX = [
    ("read own-team athlete", "GET", "/athletes/{a1}", None, "200 200 200 200 404 404"),
    ("read team athlete without account", "GET", "/athletes/{a2}", None, "200 200 200 404 404 404"),
    ("read other-team athlete", "GET", "/athletes/{b1}", None, "200 404 404 404 200 200"),
    ("edit athlete", "PATCH", "/athletes/{a1}", {"name": "acc a1"}, "200 200 403 403 404 404"),
    ("create athlete", "POST", "/athletes", {"team_id": "{teamA}", "name": "new"}, "201 201 403 403 404 404"),
    ("read team", "GET", "/teams/{teamA}", None, "200 200 200 200 404 404"),
    ("edit team rules", "PATCH", "/teams/{teamA}", {"baseline_window": 50}, "200 200 403 403 404 404"),
    ("team members", "GET", "/teams/{teamA}/members", None, "200 200 200 403 404 404"),
    ("add team member", "PUT", "/teams/{teamA}/members/{spare}", None, "204 403 403 403 403 403"),
    ("list users", "GET", "/users", None, "200 403 403 403 403 403"),
    ("create user", "POST", "/users", {"email": "acc-new-{n}@test", "role": "player", "password": PASSWORD},
     "201 403 403 403 403 403"),
    ("read a user", "GET", "/users/{spare}", None, "200 403 403 403 403 403"),
    ("edit a user", "PATCH", "/users/{spare}", {"name": "Spare"}, "200 403 403 403 403 403"),
    ("read myself", "GET", "/users/me", None, "200 200 200 200 200 200"),
    ("read session", "GET", "/sessions/{sA1}", None, "200 200 200 200 404 404"),
    ("download raw file", "GET", "/sessions/{sA1}/files/upper_arm.csv", None, "200 200 200 200 404 404"),
    ("upload for own athlete", "POST", "/sessions", "upload:a1", "422 422 403 422 404 404"),
    ("upload for team athlete", "POST", "/sessions", "upload:a2", "422 422 403 404 404 404"),
    ("upload for other team", "POST", "/sessions", "upload:b1", "422 404 404 404 422 422"),
    ("re-analyse", "POST", "/sessions/{sA1r}/reanalyze", None, "202|409 202|409 403 403 404 404"),
    ("read job", "GET", "/jobs/{jA1}", None, "200 200 200 200 404 404"),
    ("retry job (done: conflict)", "POST", "/jobs/{jA1}/retry", None, "409 409 403 409 404 404"),
    ("read throw", "GET", "/throws/{tA1}", None, "200 200 200 200 404 404"),
    ("read other-team throw", "GET", "/throws/{tB1}", None, "200 404 404 404 200 200"),
    ("read flag", "GET", "/flags/{fA1}", None, "200 200 200 200 404 404"),
    ("flag a throw", "POST", "/flags", {"throw_id": "{tA1}", "note": "look"}, "201 201 201 403 404 404"),
    ("flag other-team throw", "POST", "/flags", {"throw_id": "{tB1}", "note": "look"}, "201 404 404 404 201 403"),
    ("resolve flag", "PATCH", "/flags/{fA1}", {"resolved": False}, "200 200 200 403 404 404"),
    ("read sensor", "GET", "/sensors/{sensA}", None, "200 200 200 200 404 404"),
    ("register sensor", "POST", "/sensors", {"team_id": "{teamA}", "serial": "ACC-{n}"}, "201 201 403 403 404 404"),
    ("calibrate sensor", "POST", "/sensors/{sensA}/calibrations", {"gyroscope": {"offset_dps": [0.1, 0, 0]}},
     "201 201 403 403 404 404"),
    ("sensor calibrations", "GET", "/sensors/{sensA}/calibrations", None, "200 200 200 200 404 404"),
    ("read setup", "GET", "/setups/{setA1}", None, "200 200 200 200 404 404"),
    ("create setup", "POST", "/setups", {"athlete_id": "{a1}", "date": "2024-06-02"}, "201 201 403 201 404 404"),
]


def _fill(value, ids):
    if isinstance(value, str):
        out = value.format(n=next(_serial), **ids)
        return int(out) if out.isdigit() and value.startswith("{") else out
    if isinstance(value, dict):
        return {k: _fill(v, ids) for k, v in value.items()}
    return value


@pytest.mark.parametrize("role", ROLES)
@pytest.mark.parametrize("case,method,path,body,spec", MATRIX, ids=[m[0] for m in MATRIX])
def test_route_access(world, role, case, method, path, body, spec):
    ids, api = world["ids"], world["clients"][role]
    url = _fill(path, ids)
    if isinstance(body, str) and body.startswith("upload:"):
        r = api.upload_zip(ids[body.split(":")[1]], world["no_forearm"])
    else:
        r = api.request(method, url, json=_fill(body, ids) if body is not None else None)
    assert r.status_code in _expect(spec)[role], f"{role} {method} {url}: {r.status_code} {r.text[:300]}"


LISTS = {  # list route → the key of each item naming its athlete
    "/athletes": "id", "/sessions": "athlete_id", "/throws": "athlete_id", "/flags": "athlete_id",
    "/setups": "athlete_id",
}


@pytest.mark.parametrize("role", ROLES)
def test_lists_hold_exactly_what_the_role_sees(world, role):
    ids, api = world["ids"], world["clients"][role]
    admin = world["clients"]["admin"]
    team_a = {a["id"] for a in admin.ok("GET", "/athletes", params={"team_id": ids["teamA"], "limit": 500})["items"]}
    team_b = {a["id"] for a in admin.ok("GET", "/athletes", params={"team_id": ids["teamB"], "limit": 500})["items"]}
    assert {ids["a1"], ids["a2"]} <= team_a and team_b == {ids["b1"]}
    visible = {"admin": None, "coachA": team_a, "staffA": team_a, "playerA": {ids["a1"]},
               "coachB": team_b, "playerB": {ids["b1"]}}[role]
    for route, key in LISTS.items():
        page = api.ok("GET", route, params={"limit": 500})
        got = {item[key] for item in page["items"]}
        assert page["total"] == len(page["items"]) or page["total"] > 500
        must = {ids["a1"]} if route == "/setups" else {ids["a1"], ids["b1"]}  # what exists for each athlete
        if visible is None:
            assert must <= got, route
        else:
            mine = visible
            assert got <= mine, (route, got)
            assert must & mine <= got, (route, got)
    jobs = api.ok("GET", "/jobs", params={"limit": 500})["items"]
    sessions = {s["id"] for s in api.ok("GET", "/sessions", params={"limit": 500})["items"]}
    assert jobs and {j["session_id"] for j in jobs} <= sessions
    teams = {t["id"] for t in api.ok("GET", "/teams")["items"]}
    want = {"admin": {ids["teamA"], ids["teamB"]}, "coachB": {ids["teamB"]}, "playerB": {ids["teamB"]}}.get(
        role, {ids["teamA"]})
    assert want <= teams and (role == "admin" or teams == want)
    sensors = {s["id"] for s in api.ok("GET", "/sensors", params={"limit": 500})["items"]}
    assert (ids["sensA"] in sensors) == (role in ("admin", "coachA", "staffA", "playerA"))
    assert (ids["sensB"] in sensors) == (role in ("admin", "coachB", "playerB"))


def test_every_route_needs_a_login(server):
    spec = httpx.get(server.url + "/openapi.json").json()
    open_routes = {("post", f"{API}/auth/login"), ("get", f"{API}/health")}
    checked = 0
    for path, methods in spec["paths"].items():
        for method in methods:
            url = server.url + path.replace("{name}", "x")
            for param in ("user_id", "team_id", "athlete_id", "sensor_id", "setup_id", "session_id", "job_id",
                          "throw_id", "flag_id", "token_id"):
                url = url.replace("{" + param + "}", "1")
            r = httpx.request(method.upper(), url)
            if (method, path) in open_routes:
                assert r.status_code != 401, path
            else:
                assert r.status_code == 401, f"{method.upper()} {path}: {r.status_code}"
                checked += 1
    assert checked >= 35


def test_a_deactivated_user_is_locked_out_at_once(server, admin):
    uid = admin.ok("POST", "/users", 201, json={"email": "acc-leaver@test", "role": "coach", "password": PASSWORD})["id"]
    leaver = Api(server, "acc-leaver@test", PASSWORD)
    assert leaver.get("/users/me").status_code == 200
    admin.ok("PATCH", f"/users/{uid}", json={"active": False})
    assert leaver.get("/users/me").status_code == 401
    r = httpx.post(server.url + API + "/auth/login", json={"email": "acc-leaver@test", "password": PASSWORD})
    assert r.status_code == 401
    assert Api(server, ADMIN_EMAIL, ADMIN_PASSWORD).get("/users/me").status_code == 200
