"""Services on a real SQLite file, without HTTP: scope, throws queries, flag rules, atomic result replacement,
auth helpers, the arm slot, and the worker functions (upload check, analysis) against the core."""

from __future__ import annotations

import json
import math
import zlib
from dataclasses import replace
from datetime import date

import pytest

from throwlab.formats.bundle import load_bundle
from throwlab.formats.errors import InputError
from throwlab.formats.results_json import session_to_dict
from throwlab.jobs import worker
from throwlab.jobs.metrics import arm_slot_deg, throw_metrics
from throwlab.jobs.queue import SQLiteJobQueue
from throwlab.motion.pipeline import AnalysisSettings, analyze_session
from throwlab.services import athletes, auth, flags, results, teams, throws, users
from throwlab.services.errors import Forbidden, Invalid, NotFound
from throwlab.services.scope import Scope
from throwlab.store.db import Database, connect
from throwlab.store.migrate import migrate
from throwlab.store.raw import LocalRawStore

from .conftest import zip_bytes


@pytest.fixture
def world(tmp_path):
    """Two teams; admin, coach/staff/player of team A, coach/player of team B; athletes a1 (player), a2, b1."""
    conn = connect(tmp_path / "s.db")
    migrate(conn)
    conn.close()
    db = Database(tmp_path / "s.db")
    u = {}
    with db.write() as w:
        for name, role in (("admin", "admin"), ("coachA", "coach"), ("staffA", "staff"), ("playerA", "player"),
                           ("coachB", "coach"), ("playerB", "player")):
            u[name] = users.create_user_unchecked(w, f"{name}@t", name, role, "password-123")
        ta = teams.create_team_unchecked(w, "A", {"varus_limit_nm": 60.0, "varus_baseline_pct": 20.0,
                                                  "baseline_min_throws": 3, "baseline_window": 5})
        tb = teams.create_team_unchecked(w, "B", {})
        for m, t in (("coachA", ta), ("staffA", ta), ("coachB", tb)):
            teams.add_member_unchecked(w, t["id"], u[m].id)
        a1 = athletes.create_athlete_unchecked(w, ta["id"], "a1", {}, u["playerA"].id)
        a2 = athletes.create_athlete_unchecked(w, ta["id"], "a2", {"handedness": "left"})
        b1 = athletes.create_athlete_unchecked(w, tb["id"], "b1", {}, u["playerB"].id)
    yield {"db": db, "u": u, "teams": (ta["id"], tb["id"]), "a": {"a1": a1["id"], "a2": a2["id"], "b1": b1["id"]},
           "scope": {k: Scope(v) for k, v in u.items()}}
    db.close()


def fake_output(varus: list[float], quality: str = "ok", version: str = "test 1") -> worker.AnalysisOutput:
    rows = []
    for i, v in enumerate(varus):
        th = {"index": i, "start_s": 20.0 + 10 * i, "end_s": 23.0 + 10 * i, "time_s": [20.0 + 10 * i],
              "kinetics": {"peaks": {"elbow_varus_torque_nm": {"value": v, "time_s": 21.0}}, "release_s": None},
              "timing": {}, "quality": {"verdict": quality}, "peak_forearm_speed_dps": 3000.0 + i}
        rows.append(worker.ThrowRow(throw_metrics(th), zlib.compress(json.dumps(th).encode())))
    return worker.AnalysisOutput(session={"warnings": []}, throws=tuple(rows), handedness="right", version=version)


def add_session(world, athlete: str, recorded_at: str, out: worker.AnalysisOutput) -> int:
    db = world["db"]
    q = SQLiteJobQueue(db)
    with db.write() as w:
        sid = w.execute("INSERT INTO sessions (athlete_id, recorded_at, source, digest, status, created_at) "
                        "VALUES (?, ?, 'test', ?, 'queued', 'x')",
                        (world["a"][athlete], recorded_at, f"{athlete}{recorded_at}")).lastrowid
        q.enqueue(w, sid, None)
    job = q.claim("t", 30)
    assert q.finish(job.id, "t", lambda tx: results.store_analysis(tx, sid, out))
    return sid


def test_scope_gives_each_role_exactly_its_athletes(world):
    db, a, s = world["db"], world["a"], world["scope"]
    expected = {"admin": {"a1", "a2", "b1"}, "coachA": {"a1", "a2"}, "staffA": {"a1", "a2"}, "playerA": {"a1"},
                "coachB": {"b1"}, "playerB": {"b1"}}
    with db.read() as r:
        for who, names in expected.items():
            assert set(s[who].visible_athlete_ids(r)) == {a[n] for n in names}, who
            rows, total = athletes.list_athletes(r, s[who], 50, 0)
            assert total == len(names) and {x["id"] for x in rows} == {a[n] for n in names}
        with pytest.raises(NotFound):
            athletes.get_athlete(r, s["coachB"], a["a1"])
        with pytest.raises(NotFound):
            athletes.get_athlete(r, s["playerA"], a["a2"])
        with pytest.raises(Forbidden):
            s["staffA"].require_upload(r, a["a1"])
        assert s["playerA"].require_upload(r, a["a1"])["id"] == a["a1"]


def test_only_admins_manage_users_and_link_accounts(world):
    db, s, u = world["db"], world["scope"], world["u"]
    with db.write() as w:
        with pytest.raises(Forbidden):
            users.create_user(w, s["coachA"], "x@t", "x", "player", "password-123")
        with pytest.raises(Forbidden):
            athletes.create_athlete(w, s["coachA"], world["teams"][0], "new", {}, u["coachB"].id)
        made = athletes.create_athlete(w, s["coachA"], world["teams"][0], "new", {"body_mass_kg": 80}, None)
        assert json.loads(made["body_json"])["upper_arm"]["mass_kg"] > 0
        with pytest.raises(Invalid, match="body_mass_kg"):
            athletes.create_athlete(w, s["coachA"], world["teams"][0], "heavy", {"body_mass_kg": 900}, None)
        with pytest.raises(Invalid, match="cannot demote"):
            users.update_user(w, s["admin"], u["admin"].id, role="coach")


def test_rules_flag_absolute_limits_and_jumps_over_the_baseline(world):
    add_session(world, "a1", "2024-05-01T10:00:00Z", fake_output([40.0, 41.0, 42.0]))
    sid = add_session(world, "a1", "2024-05-02T10:00:00Z", fake_output([41.0, 55.0, 61.0, 70.0], ))
    add_session(world, "a1", "2024-05-03T10:00:00Z", fake_output([99.0], quality="bad"))
    with world["db"].read() as r:
        rows = r.execute("SELECT t.idx, f.rule, f.threshold FROM flags f JOIN throws t ON t.id = f.throw_id "
                         "WHERE f.session_id = ? ORDER BY t.idx, f.rule", (sid,)).fetchall()
        bad_flags = r.execute("SELECT count(*) FROM flags f JOIN throws t ON t.id = f.throw_id "
                              "WHERE t.quality = 'bad'").fetchone()[0]
    got = [(x["idx"], x["rule"]) for x in rows]
    # baseline of throw 1: median(40, 41, 42, 41) = 41 → 49.2 threshold; 55 > 49.2
    assert got == [(1, "varus_baseline"), (2, "varus_baseline"), (2, "varus_limit"), (3, "varus_baseline"),
                   (3, "varus_limit")]
    assert rows[0]["threshold"] == pytest.approx(41.0 * 1.2)
    assert bad_flags == 0  # a bad throw's peaks are not trusted


def test_reanalysis_replaces_throws_atomically_and_keeps_manual_flags(world):
    db, s = world["db"], world["scope"]
    sid = add_session(world, "a1", "2024-05-01T10:00:00Z", fake_output([40.0, 41.0], version="v1"))
    with db.write() as w:
        t0 = w.execute("SELECT id FROM throws WHERE session_id = ? AND idx = 0", (sid,)).fetchone()[0]
        flag = flags.create_flag(w, s["staffA"], t0, "sore after this one")
    with pytest.raises(ZeroDivisionError):  # a store that fails half-way leaves the old results
        with db.write() as w:
            results.store_analysis(w, sid, fake_output([50.0, 51.0, 52.0], version="v2"))
            1 / 0
    with db.read() as r:
        assert [x[0] for x in r.execute("SELECT analysis_version FROM throws WHERE session_id = ?", (sid,))] == \
            ["v1", "v1"]
    with db.write() as w:
        results.store_analysis(w, sid, fake_output([50.0, 51.0, 52.0], version="v2"))
    with db.read() as r:
        new = r.execute("SELECT id, idx, analysis_version FROM throws WHERE session_id = ? ORDER BY idx",
                        (sid,)).fetchall()
        assert [(x["idx"], x["analysis_version"]) for x in new] == [(0, "v2"), (1, "v2"), (2, "v2")]
        assert flags.get_flag(r, s["coachA"], flag["id"])["throw_id"] == new[0]["id"]
        assert r.execute("SELECT count(*) FROM throw_results").fetchone()[0] == 3


def test_throws_list_filters_sorts_and_pages_within_scope(world):
    db, s = world["db"], world["scope"]
    add_session(world, "a1", "2024-05-01T10:00:00Z", fake_output([40.0, 45.0, 50.0]))
    add_session(world, "a2", "2024-05-08T10:00:00Z", fake_output([30.0, 65.0]))
    add_session(world, "b1", "2024-05-09T10:00:00Z", fake_output([70.0]))

    def varus(scope, sort="-peak_elbow_varus_torque_nm", limit=50, offset=0, **kw):
        with db.read() as r:
            rows, total = throws.list_throws(r, scope, throws.ThrowFilter(**kw), sort, limit, offset)
        return [x["peak_elbow_varus_torque_nm"] for x in rows], total

    assert varus(s["coachA"]) == ([65.0, 50.0, 45.0, 40.0, 30.0], 5)
    assert varus(s["playerA"]) == ([50.0, 45.0, 40.0], 3)
    assert varus(s["admin"], limit=2, offset=1) == ([65.0, 50.0], 6)
    assert varus(s["coachA"], sort="peak_elbow_varus_torque_nm", minimum={"peak_elbow_varus_torque_nm": 41.0},
                 maximum={"peak_elbow_varus_torque_nm": 60.0}) == ([45.0, 50.0], 2)
    assert varus(s["coachA"], date_from=date(2024, 5, 8)) == ([65.0, 30.0], 2)
    assert varus(s["coachA"], date_to=date(2024, 5, 1)) == ([50.0, 45.0, 40.0], 3)
    assert varus(s["coachA"], flagged=True) == ([65.0], 1)  # team A's 60 N·m limit
    assert varus(s["coachA"], athlete_ids=(world["a"]["b1"],)) == ([], 0)  # outside the scope: nothing
    with pytest.raises(Invalid):
        varus(s["coachA"], sort="password_hash")
    with pytest.raises(Invalid):
        varus(s["coachA"], minimum={"1; DROP TABLE throws": 1.0})


def test_passwords_are_argon2id_and_csrf_tokens_are_bound_to_the_login():
    h = auth.hash_password("correct horse")
    assert h.startswith("$argon2id$")
    assert auth.verify_password(h, "correct horse") and not auth.verify_password(h, "wrong")
    tok = auth.csrf_token("secret", "session-a")
    assert auth.csrf_ok("secret", "session-a", tok, tok)
    assert not auth.csrf_ok("secret", "session-b", tok, tok)
    assert not auth.csrf_ok("other secret", "session-a", tok, tok)
    assert not auth.csrf_ok("secret", "session-a", tok, None)
    assert not auth.csrf_ok("secret", "session-a", None, tok)


def test_arm_slot_is_the_forearm_above_horizontal_in_the_frontal_plane():
    def throw(dx, dy, dz):
        return {"time_s": [0.0, 0.1, 0.2], "kinetics": {"release_s": 0.1},
                "trajectory_m": {"elbow": [[0, 0, 0]] * 3,
                                 "wrist": [[9, 9, 9], [dx, dy, dz], [9, 9, 9]]}}

    assert arm_slot_deg(throw(0.0, 0.1, 0.25)) == pytest.approx(90.0)       # overhand
    assert arm_slot_deg(throw(0.2, 0.3, 0.2)) == pytest.approx(45.0)        # three-quarters; y ignored
    assert arm_slot_deg(throw(-0.2, 0.0, 0.2)) == pytest.approx(45.0)       # a left-hander's, mirrored
    assert arm_slot_deg(throw(0.25, 0.0, 0.0)) == pytest.approx(0.0)        # sidearm
    assert arm_slot_deg(throw(0.2, 0.0, -0.2 * math.tan(math.radians(20)))) == pytest.approx(-20.0)
    assert arm_slot_deg({"time_s": [0.0], "kinetics": {"release_s": None}, "timing": {}}) is None


def test_check_upload_and_run_analysis_match_the_core(tmp_path, bundles):
    files = bundles(250.0, 2, 5)
    raw = LocalRawStore(tmp_path / "raw")
    by_zip = worker.check_upload(zip_bytes(files, folder="session/"), None, "s.zip", raw.config)
    by_files = worker.check_upload(None, files, "files", raw.config)
    assert by_zip.digest == by_files.digest  # the same files, however they came
    assert {n for n, _, _ in by_zip.files} == set(files) and all(raw.get(sha) == files[n] for n, sha, _ in by_zip.files)
    out = worker.run_analysis(None, {n: sha for n, sha, _ in by_zip.files}, None, None, raw.config)
    (tmp_path / "b").mkdir()
    for n, c in files.items():
        (tmp_path / "b" / n).write_bytes(c)
    b = load_bundle(tmp_path / "b")
    ref = session_to_dict(analyze_session(b.recording, b.athlete, replace(AnalysisSettings(),
                                                                          ball_mass_kg=b.ball_mass_kg)),
                          b.athlete, b.ball_mass_kg)  # the session part names the body model and the ball
    assert [json.loads(zlib.decompress(t.result_z)) for t in out.throws] == ref["throws"]
    assert out.session == {k: v for k, v in ref.items() if k != "throws"}
    with pytest.raises(InputError, match="forearm.csv missing"):
        worker.check_upload(None, {"upper_arm.csv": files["upper_arm.csv"]}, "files", raw.config)
