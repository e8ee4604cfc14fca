"""Security audit (issue 12, item 6): inputs that answered 500 answer a clear 4xx and store nothing.

- any integer (id, offset, count) ≥ 2^63 in a path, query, form or JSON body: SQLite's INTEGER is 64 bits, so
  the driver raised OverflowError (the fuzzer's 92 500s). Every integer the OpenAPI declares has a maximum of
  2^63 − 1, and each one sent as 2^63 answers 422 (or 404), never 5xx;
- a deeply nested session.json (RecursionError: 500, and a traceback with exit code 1 from the CLI);
- a zip with 70 000 members ("too many SQL variables": a 500 and leftover raw files);
- rows 1e-300 s apart ("internal error: OverflowError" from the analysis).

Each refusal is checked against the store: no session, no job, no raw file (as tests/server/test_bad_input.py).
"""

from __future__ import annotations

import io
import re
import subprocess
import sys
import zipfile

import httpx
import pytest

from throwlab.formats.xio_csv import XIO_COLUMNS

from .conftest import PASSWORD, Api, make_users, raw_file_count, zip_bytes

TOO_BIG = 2**63
SQLITE_MAX = 2**63 - 1


@pytest.fixture(scope="module")
def ctx(server, admin, bundles):
    team = admin.ok("POST", "/teams", 201, json={"name": "Five hundreds"})
    ids = make_users(admin, team["id"], "fh")
    coach = Api(server, "fh-coach@test", PASSWORD)
    files = bundles(250.0, 1, 61)
    up = coach.upload_zip(ids["athlete"], zip_bytes(files))
    assert up.status_code == 202, up.text
    assert coach.wait_job(up.json()["job"]["id"])["status"] == "done"
    return {"coach": coach, "admin": admin, "athlete": ids["athlete"], "team": team["id"], "files": files,
            "session": up.json()["session"]["id"], "server": server}


def _store_counts(c) -> tuple[int, int, int]:
    admin = c["admin"]
    return (admin.ok("GET", "/sessions", params={"limit": 1})["total"], admin.ok("GET", "/jobs")["total"],
            raw_file_count(c["server"]))


def _refused(c, r: httpx.Response, before: tuple[int, int, int], *words: str) -> dict:
    assert r.status_code == 422, r.text
    body = r.json()
    for w in words:
        assert w in body["detail"], body
    assert _store_counts(c) == before, "a refused upload left something behind"
    return body


# ------------------------------------------------------------------------------------ integers ≥ 2^63


def _openapi(c) -> dict:
    r = c["admin"].client.get(c["server"].url + "/openapi.json")
    assert r.status_code == 200
    return r.json()


def _resolve(spec: dict, schema: dict) -> dict:
    while "$ref" in schema:
        schema = spec["components"]["schemas"][schema["$ref"].rsplit("/", 1)[1]]
    return schema


def _integer_schemas(spec: dict, schema: dict, where: str, seen: frozenset = frozenset()):
    """(where, schema) of every integer inside ``schema`` (through $ref, anyOf, items, properties)."""
    if "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[1]
        if name in seen:
            return
        seen = seen | {name}
        schema = _resolve(spec, schema)
    if schema.get("type") == "integer":
        yield where, schema
    for sub in schema.get("anyOf", []) + schema.get("allOf", []) + schema.get("oneOf", []):
        yield from _integer_schemas(spec, sub, where, seen)
    if "items" in schema:
        yield from _integer_schemas(spec, schema["items"], where + "[]", seen)
    for key, sub in schema.get("properties", {}).items():
        yield from _integer_schemas(spec, sub, f"{where}.{key}", seen)


def _operations(spec: dict):
    for path, item in spec["paths"].items():
        for method, op in item.items():
            if method in ("get", "post", "put", "patch", "delete"):
                yield path, method, op


def test_every_integer_input_declares_the_sqlite_range(ctx):
    """The OpenAPI says what fits: every integer parameter and body field has 2^63 − 1 as its maximum."""
    spec = _openapi(ctx)
    unbounded = []
    for path, method, op in _operations(spec):
        inputs = [(f"{p['in']} {p['name']}", p["schema"]) for p in op.get("parameters", [])]
        for media in op.get("requestBody", {}).get("content", {}).values():
            inputs.append(("body", media["schema"]))
        for name, schema in inputs:
            for where, s in _integer_schemas(spec, schema, name):
                if not (s.get("maximum", float("inf")) <= SQLITE_MAX and s.get("minimum", -float("inf")) >= -SQLITE_MAX - 1):
                    unbounded.append(f"{method.upper()} {path}: {where}")
    assert not unbounded, "integers without the SQLite range:\n" + "\n".join(unbounded)


def test_every_integer_path_or_query_parameter_at_2_63_answers_4xx(ctx):
    """Each integer path / query parameter of every operation sent as 2^63 (the others valid): never a 5xx."""
    admin = ctx["admin"]
    spec = _openapi(ctx)
    tried, server_errors = 0, []
    for path, method, op in _operations(spec):
        params = [p for p in op.get("parameters", []) if p["in"] in ("path", "query")]
        ints = [p for p in params if any(True for _ in _integer_schemas(spec, p["schema"], p["name"]))]
        for target in ints:
            url = path.replace("/api/v1", "", 1)
            query = {}
            for p in params:
                is_int = p in ints
                value = TOO_BIG if p is target else (ctx["session"] if is_int else "x")
                if p["in"] == "path":
                    url = url.replace("{" + p["name"] + "}", str(value))
                elif p is target:
                    query[p["name"]] = str(value)
            url = re.sub(r"\{[^}]+\}", "x", url)
            tried += 1
            for attempt in range(2):  # after a 500 the server closes the kept-alive connection: try once more
                try:
                    r = admin.request(method.upper(), url, params=query,
                                      json={} if method in ("post", "put", "patch") else None)
                    break
                except httpx.TransportError as exc:
                    error = f"{method.upper()} {url} {query}: {type(exc).__name__}: {exc}"
            else:
                server_errors.append(error)
                continue
            if r.status_code >= 500 or r.status_code not in (404, 405, 409, 422):
                server_errors.append(f"{method.upper()} {url} {query}: {r.status_code} {r.text[:200]}")
    assert tried > 40, tried
    assert not server_errors, "\n".join(server_errors)


@pytest.mark.parametrize("method, path, body", [
    ("POST", "/teams", {"name": "big", "baseline_window": TOO_BIG}),
    ("POST", "/teams", {"name": "big", "baseline_min_throws": TOO_BIG}),
    ("POST", "/athletes", {"team_id": TOO_BIG, "name": "x"}),
    ("POST", "/athletes", {"team_id": "{team}", "name": "x", "user_id": TOO_BIG}),
    ("PATCH", "/athletes/{athlete}", {"team_id": TOO_BIG}),
    ("POST", "/sensors", {"team_id": TOO_BIG, "serial": "x"}),
    ("POST", "/setups", {"athlete_id": TOO_BIG, "date": "2026-01-01"}),
    ("POST", "/setups", {"athlete_id": "{athlete}", "date": "2026-01-01", "upper_arm_sensor_id": TOO_BIG}),
    ("POST", "/flags", {"throw_id": TOO_BIG, "note": "x"}),
    ("POST", "/live", {"athlete_id": TOO_BIG}),
    ("PATCH", "/teams/{team}", {"baseline_window": TOO_BIG}),
])
def test_integers_at_2_63_in_json_bodies_answer_422(ctx, method, path, body):
    before = _store_counts(ctx)
    fill = {"{team}": ctx["team"], "{athlete}": ctx["athlete"]}
    body = {k: fill.get(v, v) if isinstance(v, str) else v for k, v in body.items()}
    for k, v in fill.items():
        path = path.replace(k, str(v))
    r = ctx["admin"].request(method, path, json=body)
    assert r.status_code == 422, r.text
    assert _store_counts(ctx) == before


def test_integers_at_2_63_in_the_upload_form_answer_422(ctx):
    before = _store_counts(ctx)
    coach = ctx["coach"]
    r = coach.upload_zip(TOO_BIG, zip_bytes(ctx["files"]))
    assert r.status_code == 422, r.text
    r = coach.upload_zip(ctx["athlete"], zip_bytes(ctx["files"]), setup_id=str(TOO_BIG))
    assert r.status_code == 422, r.text
    assert _store_counts(ctx) == before


# ---------------------------------------------------------------------------------- nested session.json


def nested_session_json(depth: int = 100_000) -> bytes:
    return b'{"athlete": ' + b"[" * depth + b"]" * depth + b"}"


def test_a_deeply_nested_session_json_answers_422(ctx):
    before = _store_counts(ctx)
    files = dict(ctx["files"], **{"session.json": nested_session_json()})
    r = ctx["coach"].upload_zip(ctx["athlete"], zip_bytes(files))
    body = _refused(ctx, r, before, "session.json", "nested too deeply")
    assert body["file"] == "session.json"
    r = ctx["coach"].upload_files(ctx["athlete"], files)
    _refused(ctx, r, before, "session.json", "nested too deeply")


def test_a_deeply_nested_calibration_json_answers_422(ctx):
    before = _store_counts(ctx)
    files = dict(ctx["files"], **{"calibration.json": b"[" * 100_000 + b"]" * 100_000})
    r = ctx["coach"].upload_zip(ctx["athlete"], zip_bytes(files))
    _refused(ctx, r, before, "calibration.json", "nested too deeply")


def test_the_cli_refuses_a_deeply_nested_session_json_with_exit_2(tmp_path, ctx):
    bundle = tmp_path / "nested.zip"
    bundle.write_bytes(zip_bytes(dict(ctx["files"], **{"session.json": nested_session_json()})))
    r = subprocess.run([sys.executable, "-m", "throwlab", "analyze", str(bundle), "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "session.json" in r.stderr and "nested too deeply" in r.stderr
    assert "Traceback" not in r.stderr


# ------------------------------------------------------------------------------- 70 000 members


def many_members_zip(files: dict[str, bytes], n: int) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, content in files.items():
            zf.writestr(name, content)
        for i in range(n):
            zf.writestr(f"{i:x}", b"")  # short names: 70 000 entries in ~6 MB (the test server takes 8)
    return buf.getvalue()


def test_a_zip_with_70000_members_answers_422_and_stores_nothing(ctx):
    before = _store_counts(ctx)
    data = many_members_zip(ctx["files"], 70_000)
    r = ctx["coach"].upload_zip(ctx["athlete"], data, name="many.zip")
    _refused(ctx, r, before, "many.zip", "70004 entries", "at most 100")


def test_an_upload_of_too_many_separate_files_answers_422(ctx):
    before = _store_counts(ctx)
    files = dict(ctx["files"], **{f"note{i}.txt": f"{i}".encode() for i in range(150)})
    r = ctx["coach"].upload_files(ctx["athlete"], files)
    _refused(ctx, r, before, "at most 100")


# ------------------------------------------------------------------------------ 1e-300 s sample spacing


def tiny_spacing_files() -> dict[str, bytes]:
    header = ",".join(XIO_COLUMNS)
    rows = "\n".join(f"{i}e-300,0,0,0,0,0,1,20,0,40" for i in range(1, 400))
    return {"upper_arm.csv": f"{header}\n{rows}\n".encode(), "forearm.csv": f"{header}\n{rows}\n".encode()}


def test_rows_1e_300_s_apart_answer_422_naming_the_file(ctx):
    before = _store_counts(ctx)
    r = ctx["coach"].upload_zip(ctx["athlete"], zip_bytes(tiny_spacing_files()))
    body = _refused(ctx, r, before, "upper_arm.csv, line 3", "1 µs")
    assert (body["file"], body["line"], body["field"]) == ("upper_arm.csv", 3, "Time (s)")


def test_the_cli_refuses_rows_1e_300_s_apart_with_exit_2(tmp_path):
    bundle = tmp_path / "tiny"
    bundle.mkdir()
    for name, content in tiny_spacing_files().items():
        (bundle / name).write_bytes(content)
    r = subprocess.run([sys.executable, "-m", "throwlab", "analyze", str(bundle), "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "upper_arm.csv, line 3" in r.stderr and "1 µs" in r.stderr
    assert "Traceback" not in r.stderr and "OverflowError" not in r.stderr
