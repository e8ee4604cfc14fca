"""session.json's body model and ball (issue 11, items 4-5): height, sex and body table read and range-checked
with the field named; measured vs estimated carried through a JSON round trip; a baseball unless the session
says otherwise; both written into the output contract, by the library and by ``throwlab analyze``."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from throwlab.formats import InputError, athlete_from_json, athlete_to_json, load_bundle, write_bundle
from throwlab.formats.bundle import BALL_MASSES_KG, DEFAULT_BALL_MASS_KG, ball_name, parse_ball_mass
from throwlab.formats.results_json import session_to_dict
from throwlab.motion.anthropometry import SegmentGiven, build_athlete
from throwlab.motion.pipeline import AnalysisSettings, analyze_session
from throwlab.motion.simulate import SimulationSettings, simulate_session


def parse(obj: dict):
    return athlete_from_json(json.loads(json.dumps(obj)))


def err(obj: dict) -> InputError:
    with pytest.raises(InputError) as ei:
        athlete_from_json(obj)
    return ei.value


def test_height_sex_and_table_are_read_and_named_in_the_body_model():
    a, warnings = parse({"body_mass_kg": 73, "height_m": 1.77, "sex": " Male ", "body_table": "dempster_winter",
                         "forearm": {"length_m": 0.27}})
    assert warnings == []
    m = a.body_model
    assert (m.table, m.sex, m.height_m, m.height_source) == ("dempster_winter", "male", 1.77, "measured")
    assert a.upper_arm.mass_kg == pytest.approx(0.028 * 73) and a.forearm.mass_kg == pytest.approx(0.022 * 73)
    assert a.upper_arm.length_m == pytest.approx(0.2817 * 1.77 / 1.741)
    assert m.source("forearm.length_m") == "measured" and m.source("upper_arm.length_m") == "estimated"
    d, _ = parse({})
    assert (d.body_model.table, d.body_model.sex, d.body_model.height_source) == \
        ("de_leva_1996", "unspecified", "estimated")
    for sex in ("unspecified", None):
        assert parse({"sex": sex})[0].body_model.sex == "unspecified"


@pytest.mark.parametrize("key, value, words", [
    ("height_m", 0.5, "outside the plausible range 1–2.5 m"),
    ("height_m", 177, "outside the plausible range"),
    ("height_m", "1.8", "must be a number (m)"),
    ("sex", "m", 'must be "male", "female" or "unspecified", not "m"'),
    ("sex", 1, "must be"),
    ("body_table", "zatsiorsky", 'must be "de_leva_1996", "dempster_winter" or "seed_table8"'),
    ("estimated", "all", "must be a list of value names"),
])
def test_out_of_range_values_name_their_field(key, value, words):
    e = err({"body_mass_kg": 80, key: value})
    assert e.field == f"athlete.{key}" and words in e.reason, (e.field, e.reason)


def test_a_centre_of_mass_beyond_an_estimated_length_is_refused():
    e = err({"height_m": 1.2, "forearm": {"com_from_proximal_m": 0.25}})
    assert e.field == "athlete.forearm.com_from_proximal_m" and "estimated from the height" in e.reason


def test_round_trip_keeps_what_was_measured_and_re_estimates_the_rest():
    a = build_athlete(80.0, height_m=1.85, sex="female", table="de_leva_1996",
                      upper_arm=SegmentGiven(mass_kg=2.3), forearm=SegmentGiven(length_m=0.27))
    obj = athlete_to_json(a)
    assert obj["estimated"] == list(a.body_model.estimated) and "upper_arm.mass_kg" not in obj["estimated"]
    back, warnings = parse(obj)
    assert warnings == [] and back.body_model == a.body_model
    for seg in ("upper_arm", "forearm"):
        x, y = getattr(back, seg), getattr(a, seg)
        assert (x.length_m, x.mass_kg, x.com_from_proximal_m) == (y.length_m, y.mass_kg, y.com_from_proximal_m)
        np.testing.assert_array_equal(x.inertia_com_kgm2, y.inertia_com_kgm2)
    # the explicit object with a new body mass and table: the estimates follow, the measured values stay
    obj.update(body_mass_kg=100.0, body_table="seed_table8")
    c, _ = parse(obj)
    assert c.upper_arm.mass_kg == 2.3 and c.forearm.length_m == 0.27
    assert c.forearm.mass_kg == pytest.approx(0.021 * 100.0)
    assert c.upper_arm.length_m == a.upper_arm.length_m  # from the same measured height
    assert c.body_model.table == "seed_table8"
    # an estimated height is estimated again for a new sex
    d, _ = parse({**athlete_to_json(build_athlete(sex="male")), "sex": "female"})
    assert d.body_model.height_m == 1.735 and d.upper_arm.length_m == pytest.approx(0.2751)
    assert parse({"estimated": ["upper_arm.colour"]})[1] == \
        ['session.json: unknown name "upper_arm.colour" in "athlete.estimated" ignored']


# ------------------------------------------------------------------------------------------------- ball


@pytest.mark.parametrize("doc, mass", [
    ({}, 0.145), ({"ball": "baseball"}, 0.145), ({"ball": "Softball"}, 0.19), ({"ball": "none"}, 0.0),
    ({"ball_mass_kg": 0.16}, 0.16), ({"ball_mass_kg": 0}, 0.0), ({"ball": "softball", "ball_mass_kg": 0.19}, 0.19),
    ({"ball": None, "ball_mass_kg": None}, 0.145),
])
def test_the_ball_is_a_baseball_unless_the_session_says_otherwise(doc, mass):
    assert parse_ball_mass(json.dumps(doc).encode()) == mass


@pytest.mark.parametrize("doc, field, words", [
    ({"ball": "cricket"}, "ball", 'must be one of "baseball", "softball", "none"'),
    ({"ball": 0.145}, "ball", "must be one of"),
    ({"ball": "none", "ball_mass_kg": 0.145}, "ball_mass_kg", 'not the mass of "ball": "none"'),
    ({"ball_mass_kg": 2}, "ball_mass_kg", "outside the plausible range 0–1 kg"),
])
def test_bad_balls_name_their_field(doc, field, words):
    with pytest.raises(InputError) as ei:
        parse_ball_mass(json.dumps(doc).encode())
    assert ei.value.file == "session.json" and ei.value.field == field and words in ei.value.reason


def test_bundles_carry_the_ball_explicitly(tmp_path, h):
    arm = h.make_arm(10, mag=False)
    write_bundle(tmp_path / "none", arm, build_athlete(), ball_mass_kg=0.0)   # no ball, said explicitly
    b = load_bundle(tmp_path / "none")
    assert b.ball_mass_kg == 0.0 and json.loads((tmp_path / "none" / "session.json").read_text())["ball_mass_kg"] == 0
    write_bundle(tmp_path / "default", arm, build_athlete())                 # nothing said: a baseball
    assert load_bundle(tmp_path / "default").ball_mass_kg == DEFAULT_BALL_MASS_KG == 0.145
    write_bundle(tmp_path / "bare", arm)                                     # no session.json at all
    assert load_bundle(tmp_path / "bare").ball_mass_kg == 0.145
    assert [ball_name(m) for m in (0.145, 0.19, 0.0, 0.3)] == ["baseball", "softball", "none", "other"]
    assert set(BALL_MASSES_KG) == {"baseball", "softball", "none"}


# ------------------------------------------------------------------------------------- the results


@pytest.fixture(scope="module")
def sim():
    return simulate_session(SimulationSettings(fs_hz=250.0, n_throws=1, seed=5))


def test_the_results_name_the_table_the_values_and_the_ball(sim):
    athlete = athlete_from_json({"body_mass_kg": 82, "height_m": 1.88, "sex": "male",
                                 "upper_arm": {"length_m": 0.31, "sensor_position_m": [0.045, 0.01, -0.17]},
                                 "forearm": {"length_m": sim.athlete.forearm.length_m,
                                             "sensor_position_m": list(sim.athlete.forearm.sensor_position_m)}})[0]
    res = analyze_session(sim.recording, athlete, AnalysisSettings(ball_mass_kg=0.145))
    doc = json.loads(json.dumps(session_to_dict(res, athlete, 0.145), allow_nan=False))
    a = doc["athlete"]
    assert a["body_mass_kg"] == 82 and a["upper_arm"]["length_m"] == 0.31
    assert a["upper_arm"]["mass_kg"] == pytest.approx(0.0271 * 82, abs=1e-5)
    m = a["body_model"]
    assert (m["table"], m["sex"], m["height_m"]) == ("de_leva_1996", "male", 1.88) and "de Leva 1996" in m["citation"]
    assert m["sources"]["height_m"] == "measured"
    assert m["sources"]["upper_arm"] == {"length_m": "measured", "mass_kg": "estimated",
                                         "com_from_proximal_m": "estimated", "inertia_com_kgm2": "estimated",
                                         "sensor_position_m": "measured"}
    assert doc["ball"] == {"name": "baseball", "mass_kg": 0.145, "beyond_wrist_m": 0.08, "held_until": "release"}
    assert list(doc)[-1] == "throws"
    assert "athlete" not in session_to_dict(res) and "ball" not in session_to_dict(res)   # truth.json's shape
    assert session_to_dict(res, sim.athlete)["athlete"]["body_model"] is None               # set directly


def test_the_table_and_the_ball_move_the_loads(sim):
    """Same throw, same measured lengths and sensors: the loads follow the table's forearm (de Leva and
    Dempster put the hand's mass far out on it, the seed's cylinder does not) and a held ball adds to them."""
    def peak_varus(table: str, ball: float) -> float:
        a = athlete_from_json({**{k: v for k, v in athlete_to_json(sim.athlete).items()
                                  if k in ("body_mass_kg", "handedness")},
                               "body_table": table,
                               **{seg: {"length_m": getattr(sim.athlete, seg).length_m,
                                        "sensor_position_m": list(getattr(sim.athlete, seg).sensor_position_m)}
                                  for seg in ("upper_arm", "forearm")}})[0]
        th = analyze_session(sim.recording, a, AnalysisSettings(ball_mass_kg=ball)).throws[0]
        return th.peaks["elbow_varus_torque_nm"].value

    v = {(t, b): peak_varus(t, b) for t in ("de_leva_1996", "dempster_winter", "seed_table8") for b in (0.0, 0.145)}
    for t in ("de_leva_1996", "dempster_winter", "seed_table8"):
        assert v[t, 0.145] > 1.05 * v[t, 0.0], t
    assert v["de_leva_1996", 0.0] > 1.2 * v["seed_table8", 0.0]
    assert v["dempster_winter", 0.0] == pytest.approx(v["de_leva_1996", 0.0], rel=0.15)


def test_throwlab_analyze_writes_athlete_and_ball_and_refuses_a_bad_height(sim, tmp_path):
    good, bad = tmp_path / "good", tmp_path / "bad"
    for folder, extra in ((good, {}), (bad, {"height_m": 17.5})):
        write_bundle(folder, sim.recording)
        (folder / "session.json").write_text(json.dumps({"athlete": {"body_mass_kg": 80, "sex": "female", **extra}}))
    out = tmp_path / "res.json"
    r = subprocess.run([sys.executable, "-m", "throwlab", "analyze", str(good), "--json", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "body: de_leva_1996 (sex female, height 1.735 m estimated; 10 of 10 segment values estimated)" in r.stdout
    assert "a baseball of 0.145 kg held until release" in r.stdout
    doc = json.loads(out.read_text())
    assert doc["ball"]["name"] == "baseball" and doc["athlete"]["body_model"]["sex"] == "female"
    r = subprocess.run([sys.executable, "-m", "throwlab", "analyze", str(good), "--ball-mass", "0", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "no ball" in r.stdout, r.stderr
    r = subprocess.run([sys.executable, "-m", "throwlab", "analyze", str(bad), "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "athlete.height_m" in r.stderr and "17.5 m" in r.stderr, r.stderr
