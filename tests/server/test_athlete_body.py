"""The athlete record's height, sex and body table (issue 11, item 4) and the default ball (item 5), through a real
server and a real SQLite file; migration 0005 on records written before it, with or without migration 0004."""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import pytest

from throwlab.formats.bundle import SESSION_FILE, athlete_from_json
from throwlab.motion.anthropometry import FOREARM_DEFAULTS, UPPER_ARM_DEFAULTS, segment_params
from throwlab.store.db import connect
from throwlab.store.migrate import MIGRATIONS_DIR, migrate

from .conftest import bundle_files, zip_bytes

BODY_MIGRATION = MIGRATIONS_DIR / "0005_athlete_body.sql"


# ------------------------------------------------------------------------------------------- migration


def legacy_body(body_mass_kg: float, upper_arm: dict | None = None, forearm: dict | None = None) -> dict:
    """An athlete's body_json as the code before migration 0005 wrote it: every value explicit, the defaults
    of the time (the seed's Table 8, cylinders, 0.30 / 0.26 m, sensors on the axis) where nothing was given."""
    def seg(s) -> dict:
        return {"length_m": s.length_m, "mass_kg": s.mass_kg, "com_from_proximal_m": s.com_from_proximal_m,
                "inertia_com_kgm2": s.inertia_com_kgm2.tolist(), "sensor_position_m": s.sensor_position_m.tolist()}
    return {"body_mass_kg": body_mass_kg, "handedness": "right",
            "upper_arm": seg(segment_params(body_mass_kg, UPPER_ARM_DEFAULTS, **(upper_arm or {}))),
            "forearm": seg(segment_params(body_mass_kg, FOREARM_DEFAULTS, **(forearm or {})))}


LEGACY = [legacy_body(80.0),
          legacy_body(91.3, upper_arm={"length_m": 0.32, "mass_kg": 2.5},
                      forearm={"sensor_position_m": [0.01, 0.0, -0.2], "com_from_proximal_m": 0.14}),
          {}]


def _migrated(tmp_path: Path, name: str, with_0004: bool) -> sqlite3.Connection:
    """A database at the migrations before 0005 holding LEGACY athletes, then migrated to 0005. Without 0004
    the body migration runs as the next number after 0003 (the two only touch different tables)."""
    folder = tmp_path / name
    folder.mkdir()
    before = [p for p in sorted(MIGRATIONS_DIR.glob("*.sql")) if p.name < "0005"]
    before = before if with_0004 else [p for p in before if p.name < "0004"]
    for p in before:
        shutil.copy(p, folder)
    conn = connect(tmp_path / f"{name}.db")
    assert migrate(conn, folder) == list(range(1, len(before) + 1))
    conn.execute("INSERT INTO teams (name, created_at) VALUES ('red', '2024-05-01T10:00:00Z')")
    for k, body in enumerate(LEGACY):
        conn.execute("INSERT INTO athletes (team_id, name, handedness, body_mass_kg, body_json, created_at) "
                     "VALUES (1, ?, 'right', ?, ?, '2024-05-01T10:00:00Z')",
                     (f"A{k}", body.get("body_mass_kg", 75.0), json.dumps(body)))
    shutil.copy(BODY_MIGRATION, folder / f"{len(before) + 1:04d}_athlete_body.sql")
    assert migrate(conn, folder) == [len(before) + 1]
    return conn


def test_migration_0005_marks_the_old_defaults_estimated_with_or_without_0004(tmp_path):
    rows = {}
    for with_0004 in (True, False):
        conn = _migrated(tmp_path, f"m{int(with_0004)}", with_0004)
        cols = [r[1] for r in conn.execute("PRAGMA table_info(athletes)")]
        assert cols[-2:] == ["height_m", "sex"]
        rows[with_0004] = [tuple(r) for r in conn.execute("SELECT * FROM athletes ORDER BY id")]
        for r in conn.execute("SELECT height_m, sex FROM athletes"):
            assert tuple(r) == (None, None)
        with pytest.raises(sqlite3.IntegrityError):
            conn.execute("UPDATE athletes SET sex = 'x' WHERE id = 1")
    assert rows[True] == rows[False]

    bodies = [json.loads(r[0]) for r in conn.execute("SELECT body_json FROM athletes ORDER BY id")]
    every = [f"{s}.{k}" for s in ("upper_arm", "forearm") for k in
             ("length_m", "mass_kg", "com_from_proximal_m", "inertia_com_kgm2", "sensor_position_m")]
    assert bodies[0]["estimated"] == every                      # nothing was measured
    assert bodies[1]["estimated"] == ["upper_arm.com_from_proximal_m", "upper_arm.inertia_com_kgm2",
                                      "upper_arm.sensor_position_m", "forearm.length_m", "forearm.mass_kg",
                                      "forearm.inertia_com_kgm2"]
    assert bodies[2] == {"estimated": []}
    # read now: the old defaults are estimated from the default table, the measured values stay
    a = athlete_from_json(bodies[0])[0]
    assert a.upper_arm.mass_kg == pytest.approx(0.0263 * 80.0) and a.upper_arm.length_m != 0.30
    b = athlete_from_json(bodies[1])[0]
    assert (b.upper_arm.length_m, b.upper_arm.mass_kg, b.forearm.com_from_proximal_m) == (0.32, 2.5, 0.14)
    assert list(b.forearm.sensor_position_m) == [0.01, 0.0, -0.2]
    assert b.body_model.source("upper_arm.mass_kg") == "measured"
    assert b.body_model.source("upper_arm.inertia_com_kgm2") == "estimated"


# ------------------------------------------------------------------------------------------------ API


@pytest.fixture(scope="module")
def team(admin):
    return admin.ok("POST", "/teams", 201, json={"name": "Body"})


def test_the_record_keeps_height_and_sex_and_the_estimates_follow(admin, team):
    a = admin.ok("POST", "/athletes", 201, json={"team_id": team["id"], "name": "Tall", "body_mass_kg": 73,
                                                 "height_m": 1.77, "sex": "male", "upper_arm": {"length_m": 0.29}})
    assert (a["height_m"], a["sex"]) == (1.77, "male")
    body = a["body"]
    assert (body["height_m"], body["sex"], body["body_table"]) == (1.77, "male", "de_leva_1996")
    assert body["upper_arm"]["length_m"] == 0.29 and body["upper_arm"]["mass_kg"] == pytest.approx(0.0271 * 73)
    assert body["forearm"]["length_m"] == pytest.approx(0.2689 * 1.77 / 1.741)
    assert "height_m" not in body["estimated"] and "upper_arm.length_m" not in body["estimated"]
    assert "forearm.length_m" in body["estimated"]

    # a new body mass and table: the estimated values follow, the measured ones stay
    b = admin.ok("PATCH", f"/athletes/{a['id']}", json={"body_mass_kg": 90, "body_table": "dempster_winter"})["body"]
    assert b["upper_arm"]["length_m"] == 0.29 and b["upper_arm"]["mass_kg"] == pytest.approx(0.028 * 90)
    assert b["forearm"]["com_from_proximal_m"] == pytest.approx(0.682 * b["forearm"]["length_m"])
    # a segment value set by PATCH becomes measured; the segment's other values are kept
    c = admin.ok("PATCH", f"/athletes/{a['id']}", json={"forearm": {"mass_kg": 1.7}})
    assert c["body"]["forearm"]["mass_kg"] == 1.7 and "forearm.mass_kg" not in c["body"]["estimated"]
    assert c["body"]["forearm"]["length_m"] == b["forearm"]["length_m"]
    # height and sex cleared: estimated again (de Leva's mean of both sexes), the columns say so
    d = admin.ok("PATCH", f"/athletes/{a['id']}", json={"height_m": None, "sex": None})
    assert (d["height_m"], d["sex"]) == (None, None)
    assert d["body"]["height_m"] == 1.738 and d["body"]["sex"] == "unspecified" and "height_m" in d["body"]["estimated"]
    assert d["body"]["forearm"]["length_m"] == pytest.approx((0.2689 + 0.2643) / 2)


@pytest.mark.parametrize("change, field", [
    ({"height_m": 0.4}, "athlete.height_m"),
    ({"height_m": 3.1}, "athlete.height_m"),
])
def test_out_of_range_bodies_are_422_naming_the_field(admin, team, change, field):
    r = admin.post("/athletes", json={"team_id": team["id"], "name": "Bad", **change})
    assert r.status_code == 422 and field in r.text, r.text
    ok = admin.ok("POST", "/athletes", 201, json={"team_id": team["id"], "name": "Fine"})
    r = admin.patch(f"/athletes/{ok['id']}", json=change)
    assert r.status_code == 422 and field in r.text, r.text
    for bad in ({"sex": "m"}, {"body_table": "zatsiorsky"}):
        assert admin.post("/athletes", json={"team_id": team["id"], "name": "Bad", **bad}).status_code == 422


def test_an_upload_without_session_json_uses_the_record_and_says_so(admin, team, tmp_path):
    a = admin.ok("POST", "/athletes", 201, json={"team_id": team["id"], "name": "Record", "body_mass_kg": 84,
                                                 "height_m": 1.91, "sex": "male"})
    files = {k: v for k, v in bundle_files(250.0, 1, 7).items() if k != SESSION_FILE}
    up = admin.upload_zip(a["id"], zip_bytes(files))
    assert up.status_code == 202, up.text
    job = admin.wait_job(up.json()["job"]["id"], timeout=120)
    assert job["status"] == "done", job
    analysis = admin.ok("GET", f"/sessions/{up.json()['session']['id']}")["analysis"]
    model = analysis["athlete"]["body_model"]
    assert (model["table"], model["sex"], model["height_m"]) == ("de_leva_1996", "male", 1.91)
    assert model["sources"]["height_m"] == "measured"
    assert model["sources"]["upper_arm"]["mass_kg"] == "estimated"
    assert analysis["athlete"]["upper_arm"]["mass_kg"] == pytest.approx(0.0271 * 84, abs=1e-5)
    assert analysis["ball"] == {"name": "baseball", "mass_kg": 0.145, "beyond_wrist_m": 0.08, "held_until": "release"}


def test_a_live_session_holds_a_baseball_unless_told_otherwise(admin, team):
    a = admin.ok("POST", "/athletes", 201, json={"team_id": team["id"], "name": "Live"})
    live = admin.ok("POST", "/live", 201, json={"athlete_id": a["id"]})
    assert live["ball_mass_kg"] == 0.145
    assert admin.ok("GET", f"/live/{live['session']['id']}")["ball_mass_kg"] == 0.145
    none = admin.ok("POST", "/live", 201, json={"athlete_id": a["id"], "ball_mass_kg": 0})
    assert none["ball_mass_kg"] == 0.0
    for sid in (live["session"]["id"], none["session"]["id"]):
        admin.ok("POST", f"/live/{sid}/end", 202)
