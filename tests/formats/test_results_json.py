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
