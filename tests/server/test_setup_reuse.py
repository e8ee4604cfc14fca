"""A sensor setup of the day: the first session's alignment (and magnetic reference) is stored on the setup,
and a later session of the same setup that has no alignment trial of its own is analysed with it."""

from __future__ import annotations

import tempfile
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from tests.server.conftest import Api, make_users, zip_bytes
from throwlab.formats.bundle import write_bundle
from throwlab.motion.recording import ArmRecording, ImuRecording
from throwlab.motion.simulate import SimulationSettings, simulate_session


def _files(recording: ArmRecording, athlete) -> dict[str, bytes]:
    with tempfile.TemporaryDirectory() as tmp:
        write_bundle(tmp, recording, athlete)
        return {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir())}


def test_a_later_session_of_the_setup_reuses_its_alignment(server, admin):
    team = admin.ok("POST", "/teams", 201, json={"name": "reuse team"})
    ids = make_users(admin, team["id"], "reuse")
    coach = Api(server, "reuse-coach@test", "player-password-1")
    today = datetime.now(timezone.utc).date().isoformat()   # a setup is reused on its own day only
    setup = coach.ok("POST", "/setups", 201, json={"athlete_id": ids["athlete"], "date": today})
    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=2, seed=93))
    first = coach.upload_zip(ids["athlete"], zip_bytes(_files(sim.recording, sim.athlete)), setup_id=setup["id"])
    assert first.status_code == 202, first.text
    assert coach.wait_job(first.json()["job"]["id"])["status"] == "done"
    stored = coach.ok("GET", f"/setups/{setup['id']}")["alignment"]
    assert stored and stored["upper_arm"]["magnetic_reference_g_ut"] is not None
    # the same sensors later: the recording starts at the first throw's set position (no alignment trial)
    throws_first = coach.ok("GET", "/throws", params={"session_id": first.json()["session"]["id"]})["items"]
    cut_s = min(t["start_s"] for t in throws_first) - 1.0

    def cut(r: ImuRecording) -> ImuRecording:
        i = int(np.searchsorted(r.t_s, cut_s))
        return ImuRecording(r.t_s[i:], r.gyr_rps[i:], r.acc_mps2[i:], r.mag_ut[i:])

    later = ArmRecording(cut(sim.recording.upper_arm), cut(sim.recording.forearm))
    second = coach.upload_zip(ids["athlete"], zip_bytes(_files(later, sim.athlete)), setup_id=setup["id"])
    assert second.status_code == 202, second.text
    assert coach.wait_job(second.json()["job"]["id"])["status"] == "done"
    throws_second = coach.ok("GET", "/throws", params={"session_id": second.json()["session"]["id"]})["items"]
    assert len(throws_second) == len(throws_first) == 2
    for a, b in zip(sorted(throws_first, key=lambda t: t["index"]), sorted(throws_second, key=lambda t: t["index"])):
        assert abs(a["peak_elbow_varus_torque_nm"] - b["peak_elbow_varus_torque_nm"]) <= 0.02 * a["peak_elbow_varus_torque_nm"]
    detail = coach.ok("GET", f"/sessions/{second.json()['session']['id']}")
    assert detail["analysis"]["alignment_source"] == "reused"


def test_the_setups_sensor_calibrations_are_applied_to_an_upload(server, admin):
    """Raw (uncalibrated) sensor files uploaded for a setup whose sensors have calibrations are analysed
    calibrated — the same throws as the bundle carrying those calibrations in its calibration.json; a
    bundle's own calibration.json wins over the setup's."""
    import json

    from throwlab.cli import uncalibrated

    team = admin.ok("POST", "/teams", 201, json={"name": "calibrated team"})
    ids = make_users(admin, team["id"], "cal")
    coach = Api(server, "cal-coach@test", "player-password-1")
    sim = simulate_session(SimulationSettings(fs_hz=250.0, n_throws=2, seed=61))
    raw, cal_text = uncalibrated(sim.recording, 5)
    cals = json.loads(cal_text)
    sensors = {imu: coach.ok("POST", "/sensors", 201, json={"team_id": team["id"], "serial": f"SN-{imu}"})["id"]
               for imu in ("upper_arm", "forearm")}
    for imu, sensor_id in sensors.items():
        coach.ok("POST", f"/sensors/{sensor_id}/calibrations", 201, json=cals[imu])
    today = datetime.now(timezone.utc).date().isoformat()
    setup = coach.ok("POST", "/setups", 201, json={"athlete_id": ids["athlete"], "date": today,
                                                   "upper_arm_sensor_id": sensors["upper_arm"],
                                                   "forearm_sensor_id": sensors["forearm"]})

    def throws_of(files: dict[str, bytes], **form) -> list[dict]:
        up = coach.upload_zip(ids["athlete"], zip_bytes(files), **form)
        assert up.status_code == 202, up.text
        assert coach.wait_job(up.json()["job"]["id"])["status"] == "done"
        items = coach.ok("GET", "/throws", params={"session_id": up.json()["session"]["id"]})["items"]
        return sorted(items, key=lambda t: t["index"])

    raw_files = _files(raw, sim.athlete)
    with_setup = throws_of(raw_files, setup_id=setup["id"])
    own_file = throws_of({**raw_files, "calibration.json": cal_text.encode(), "notes.txt": b"own calibration"})
    uncal = throws_of({**raw_files, "notes.txt": b"no calibration"})
    # the bundle's own calibration wins: a wrong one in the setup is not applied on top of it
    coach.ok("POST", f"/sensors/{sensors['forearm']}/calibrations", 201, json=cals["upper_arm"])
    both = throws_of({**raw_files, "calibration.json": cal_text.encode(), "notes.txt": b"both"}, setup_id=setup["id"])
    assert len(with_setup) == len(own_file) == len(both) == 2
    for a, b in zip(both, own_file):
        assert a["peak_elbow_extension_dps"] == b["peak_elbow_extension_dps"]
    key = "peak_elbow_extension_dps"
    for a, b in zip(with_setup, own_file):
        assert abs(a[key] - b[key]) <= 1e-6 * abs(b[key]) and a["quality"] == b["quality"]
    # it matters: without calibration the loads move by tens of % (and the verdict says so)
    varus = "peak_elbow_varus_torque_nm"
    assert any(abs(a[varus] - b[varus]) > 0.05 * abs(b[varus]) for a, b in zip(uncal, own_file))
    assert all(a["quality"] != "ok" for a in uncal)
