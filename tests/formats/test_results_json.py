"""The output contract's two forms: lists for json, and numpy arrays for orjson (the live path). Both give
the same JSON text and the same stored metrics."""

from __future__ import annotations

import json

import numpy as np
import orjson

from throwlab.formats.results_json import throw_to_dict
from throwlab.jobs.metrics import throw_metrics
from throwlab.motion.pipeline import analyze_session
from throwlab.motion.simulate import SimulationSettings, simulate_session


def test_the_array_form_writes_the_same_json_and_metrics():
    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=1, seed=12, ball_mass_kg=0.145))
    th = analyze_session(sim.recording, sim.athlete).throws[0]
    lists, arrays = throw_to_dict(th), throw_to_dict(th, arrays=True)
    assert isinstance(arrays["time_s"], np.ndarray) and arrays["time_s"].flags.c_contiguous
    assert isinstance(arrays["kinetics"]["vectors_g"]["elbow_force_n"], np.ndarray)
    as_orjson = orjson.dumps(arrays, option=orjson.OPT_SERIALIZE_NUMPY)
    assert as_orjson == orjson.dumps(lists)
    assert json.loads(as_orjson) == json.loads(json.dumps(lists))
    assert throw_metrics(arrays) == throw_metrics(lists) and throw_metrics(lists)["arm_slot_deg"] is not None


def test_the_fast_writer_gives_the_same_session_json_and_stays_strict(tmp_path):
    """``dumps_fast`` (orjson, numpy arrays: what ``throwlab analyze --json`` writes) against the standard
    library's strict JSON of the list form: the same values everywhere; a NaN still refuses, naming where
    (orjson alone would have written null)."""
    from throwlab.formats.results_json import NonFiniteResult, dumps_fast, dumps_strict, session_to_dict

    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=1, seed=13))
    res = analyze_session(sim.recording, sim.athlete)
    fast = json.loads(dumps_fast(session_to_dict(res, sim.athlete, 0.145, arrays=True)))
    slow = json.loads(dumps_strict(session_to_dict(res, sim.athlete, 0.145)))
    assert fast == slow and fast["throws"]
    doc = session_to_dict(res, arrays=True)
    doc["throws"][0]["rotations_dps"]["elbow_fx_es"][5] = np.nan
    try:
        dumps_fast(doc)
    except NonFiniteResult as e:
        assert e.path == "throws[0].rotations_dps.elbow_fx_es[5]"
    else:
        raise AssertionError("a NaN was written")
