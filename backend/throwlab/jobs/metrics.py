"""The per-throw metric columns of the ``throws`` table, read from one throw of the output contract.

Everything is read from the contract (``kinetics.peaks``, ``timing``, ``trajectory_m``); nothing is recomputed
from samples. The one derived number is the arm slot:

**arm slot** (``arm_slot_deg``): the angle of the forearm (elbow → wrist) above the horizontal at ball release,
measured in the frontal plane — the plane of the global X (thrower's right) and Z (up) axes, i.e. the arm as
seen by someone standing at the target. ``atan2(z, |x|)`` of the forearm vector with its Y (toward the target)
component dropped: 90° = straight overhand, about 45° = three-quarters, 0° = sidearm, negative = submarine.
``|x|`` gives left- and right-handers the same meaning. Release is the contract's ``kinetics.release_s`` (the
peak of upper-arm internal rotation), else the timing's internal-rotation peak; without either, NULL.
"""

from __future__ import annotations

import bisect
import math
from typing import Any

#: metric column → (source, key) in a contract throw; "peak" reads kinetics.peaks[key].value.
PEAK_COLUMNS: dict[str, str] = {
    "peak_elbow_varus_torque_nm": "elbow_varus_torque_nm",
    "peak_shoulder_ir_torque_nm": "shoulder_internal_rotation_torque_nm",
    "peak_ir_velocity_dps": "upper_arm_internal_rotation_dps",
    "peak_elbow_extension_dps": "elbow_extension_dps",
    "peak_pronation_dps": "forearm_pronation_dps",
    "peak_elbow_force_n": "elbow_force_n",
}
#: Every numeric metric column (filters and sorts of the throws list use exactly these).
METRIC_COLUMNS: tuple[str, ...] = (*PEAK_COLUMNS, "peak_forearm_speed_dps", "arm_slot_deg")


def release_time_s(throw: dict) -> float | None:
    kin = throw.get("kinetics") or {}
    if kin.get("release_s") is not None:
        return float(kin["release_s"])
    ir = (throw.get("timing") or {}).get("upper_arm_internal_rotation")
    return float(ir["peak_s"]) if ir else None


def arm_slot_deg(throw: dict) -> float | None:
    """The arm slot (module docstring) of a contract throw, degrees; None without a release time."""
    t_rel = release_time_s(throw)
    t = throw.get("time_s")  # a list, or a numpy array (results_json.throw_to_dict(arrays=True))
    traj = throw.get("trajectory_m") or {}
    if t_rel is None or t is None or len(t) == 0 or "elbow" not in traj or "wrist" not in traj:
        return None
    i = min(max(bisect.bisect_left(t, t_rel), 0), len(t) - 1)
    if i > 0 and abs(t[i - 1] - t_rel) < abs(t[i] - t_rel):
        i -= 1
    ex, _, ez = traj["elbow"][i]
    wx, _, wz = traj["wrist"][i]
    dx, dz = wx - ex, wz - ez
    if dx == 0 and dz == 0:
        return None
    return math.degrees(math.atan2(dz, abs(dx)))


def throw_metrics(throw: dict) -> dict[str, Any]:
    """The ``throws`` row values of one contract throw (except ids, times of the session and version)."""
    peaks = (throw.get("kinetics") or {}).get("peaks") or {}
    row: dict[str, Any] = {
        "idx": int(throw["index"]),
        "start_s": float(throw["start_s"]),
        "end_s": float(throw["end_s"]),
        "release_s": release_time_s(throw),
        "quality": (throw.get("quality") or {}).get("verdict", "bad"),
    }
    for col, key in PEAK_COLUMNS.items():
        p = peaks.get(key)
        row[col] = None if p is None else float(p["value"])
    if row["peak_ir_velocity_dps"] is None:  # older results: the timing lobe holds the same peak
        lobe = (throw.get("timing") or {}).get("upper_arm_internal_rotation")
        row["peak_ir_velocity_dps"] = None if lobe is None else float(lobe["peak_dps"])
    speed = throw.get("peak_forearm_speed_dps")
    row["peak_forearm_speed_dps"] = None if speed is None else float(speed)
    slot = arm_slot_deg(throw)
    row["arm_slot_deg"] = None if slot is None else round(slot, 2)
    return row
