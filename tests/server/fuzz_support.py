"""What the API fuzzing (tests/server/test_api_fuzz.py, bench/fuzz_api.py) shares: a seeded world on a real
server, and a hook that puts its real ids into generated paths.

The world: a team with a coach (the fuzzing user: a real account, a real bearer token), staff and a player,
an athlete with an analysed session (its throws, raw files and job), a sensor, a setup and a flag. Generated
path parameters (``session_id``, ``throw_id``, …) are the world's real ids half of the time — otherwise almost
every request would be a 404 and the routes behind the lookups would go untested.
"""

from __future__ import annotations

from datetime import date

from .conftest import PASSWORD, Api, make_users, zip_bytes

#: Checks every answer must pass: no 5xx, status codes, content types, headers and bodies as the OpenAPI
#: document declares them.
CHECK_NAMES = ("not_a_server_error", "status_code_conformance", "content_type_conformance",
               "response_headers_conformance", "response_schema_conformance")
#: Not fuzzed: the live event stream never ends by design (server-sent events of a live session).
EXCLUDED_PATH_REGEX = r"/events$"


def seed_world(server, admin: Api, bundle_files: dict[str, bytes], prefix: str = "fuzz") -> dict:
    """Create the world; returns {"coach": Api, "token": bearer header, "ids": {path parameter: value}}."""
    team = admin.ok("POST", "/teams", 201, json={"name": f"{prefix} team"})
    ids = make_users(admin, team["id"], prefix)
    coach = Api(server, f"{prefix}-coach@test", PASSWORD)
    up = coach.upload_zip(ids["athlete"], zip_bytes(bundle_files))
    assert up.status_code == 202, up.text
    job = coach.wait_job(up.json()["job"]["id"])
    assert job["status"] == "done", job
    sid = up.json()["session"]["id"]
    throw = coach.ok("GET", "/throws", params={"session_id": sid})["items"][0]
    sensor = coach.ok("POST", "/sensors", 201, json={"team_id": team["id"], "serial": f"{prefix.upper()}-1"})
    setup = coach.ok("POST", "/setups", 201, json={"athlete_id": ids["athlete"], "date": date.today().isoformat(),
                                                   "upper_arm_sensor_id": sensor["id"]})
    flag = coach.ok("POST", "/flags", 201, json={"throw_id": throw["id"], "note": "fuzz"})
    name = coach.ok("GET", f"/sessions/{sid}")["files"][0]["name"]
    spare = coach.ok("POST", "/auth/tokens", 201, json={"name": "spare"})  # for DELETE /auth/tokens/{id}: not
    known = {"team_id": team["id"], "user_id": ids["coach"], "athlete_id": ids["athlete"],  # the one in use
             "session_id": sid, "throw_id": throw["id"], "job_id": job["id"], "sensor_id": sensor["id"],
             "upper_arm_sensor_id": sensor["id"], "forearm_sensor_id": sensor["id"], "setup_id": setup["id"],
             "flag_id": flag["id"], "token_id": spare["id"], "name": name}
    return {"coach": coach, "token": coach.client.headers["Authorization"], "ids": known}


def refresh(world: dict) -> None:
    """Follow what the fuzzing changed: a re-analysis gives the session new throws (and a new job)."""
    coach, known = world["coach"], world["ids"]
    items = coach.ok("GET", "/throws", params={"session_id": known["session_id"]})["items"]
    if items:
        known["throw_id"] = items[0]["id"]
    known["job_id"] = coach.ok("GET", f"/sessions/{known['session_id']}")["job_id"] or known["job_id"]


def use_known_ids(schema, known: dict) -> None:
    """Register on ``schema`` hooks making each generated id (path, query, JSON body) the world's value half
    the time (``known`` is read when a case is drawn: :func:`refresh` may update it)."""
    from hypothesis import strategies as st

    def mixer(values):
        if not isinstance(values, dict):
            return st.just(values)
        keys = [k for k, v in values.items() if k in known and isinstance(v, type(known[k]))]
        if not keys:
            return st.just(values)
        return st.lists(st.booleans(), min_size=len(keys), max_size=len(keys)).map(
            lambda flips: {**values, **{k: known[k] for k, f in zip(keys, flips) if f}})

    @schema.hook
    def before_generate_path_parameters(context, strategy):
        return strategy.flatmap(mixer)

    @schema.hook
    def before_generate_query(context, strategy):
        return strategy.flatmap(mixer)

    @schema.hook
    def before_generate_body(context, strategy):
        return strategy.flatmap(mixer)
