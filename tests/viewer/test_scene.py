"""The 3-D replay's content, checked from the recorded .viser file itself (no browser): the arm is the core's
arm at every frame, the peak-load pose sits at the peak's time, the scene tree mirrors the frames, and the
animation only moves frames."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from throwlab.formats.results_json import session_to_dict
from throwlab.motion.pipeline import analyze_session
from throwlab.motion.simulate import SimulationSettings, simulate_session
from throwlab.viewer.scene import plan_throw_scene, read_recording, record_throw_scene


@pytest.fixture(scope="module")
def throw():
    sim = simulate_session(SimulationSettings(fs_hz=500.0, n_throws=1, seed=61))
    return session_to_dict(analyze_session(sim.recording, sim.athlete))["throws"][0]


@pytest.fixture(scope="module")
def recording(throw):
    return read_recording(record_throw_scene(throw))


def _rot(wxyz):
    w, x, y, z = wxyz
    return Rotation.from_quat([x, y, z, w])


def _replay(rec: dict) -> list[dict]:
    """Scene state ({node: {"position", "wxyz"}}) after each distinct message time, in order."""
    state: dict[str, dict] = {}
    out, last_t = [], None
    for t, msg in rec["messages"]:
        if last_t is not None and t != last_t:
            out.append({k: dict(v) for k, v in state.items()})
        last_t = t
        node = state.setdefault(msg.get("name", ""), {})
        if msg["type"] == "SetPositionMessage":
            node["position"] = np.asarray(msg["position"])
        elif msg["type"] == "SetOrientationMessage":
            node["wxyz"] = np.asarray(msg["wxyz"])
        elif "props" in msg:  # node creation carries its initial pose in props or defaults
            node.setdefault("position", np.zeros(3))
            node.setdefault("wxyz", np.array([1.0, 0, 0, 0]))
    out.append(state)
    return out


def test_the_wrist_node_is_the_cores_wrist_at_every_frame(throw, recording):
    plan = plan_throw_scene(throw)
    frames = _replay(recording)
    assert len(frames) == plan.frame_index.size
    wrist = np.asarray(throw["trajectory_m"]["wrist"])
    for k in (0, len(frames) // 3, len(frames) // 2, len(frames) - 1):
        um, fm = frames[k]["/world/upper_arm"], frames[k]["/world/upper_arm/forearm"]
        p = um["position"] + _rot(um["wxyz"]).apply(fm["position"] + _rot(fm["wxyz"]).apply(
            [0, 0, -plan.forearm_length_m]))
        np.testing.assert_allclose(p, wrist[plan.frame_index[k]], atol=2e-3)


def test_the_peak_load_pose_sits_at_the_peaks_time(throw, recording):
    plan = plan_throw_scene(throw)
    t = np.asarray(throw["time_s"])
    peak = throw["kinetics"]["peaks"]["elbow_varus_torque_nm"]
    pose = next(p for p in plan.peak_poses if "varus" in p.label)
    assert abs(pose.time_s - peak["time_s"]) <= np.median(np.diff(t))
    i = int(np.argmin(np.abs(t - peak["time_s"])))
    np.testing.assert_allclose(pose.elbow, np.asarray(throw["trajectory_m"]["elbow"])[i], atol=1e-9)
    labels = {m["name"]: m for _, m in recording["messages"] if m["type"] == "LabelMessage"}
    assert any(f"{peak['value']:.0f} N·m" in m["props"]["text"] for m in labels.values())
    assert "/world/peaks/peak_elbow_varus_torque/arrows" in {m.get("name") for _, m in recording["messages"]}


def test_scene_tree_mirrors_the_frames_and_only_poses_move(recording):
    names = {m.get("name") for _, m in recording["messages"]}
    assert {"/world/upper_arm", "/world/upper_arm/imu", "/world/upper_arm/forearm",
            "/world/upper_arm/forearm/imu", "/world/paths/wrist", "/world/paths/elbow"} <= names
    later = {m["type"] for t, m in recording["messages"] if t > 0}
    assert later <= {"SetPositionMessage", "SetOrientationMessage"}
    assert recording["durationSeconds"] > 5.0   # slowed down: a ~3 s window at 4×
