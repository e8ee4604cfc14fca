"""Score results against a truth, both in the output contract (dicts, as in the JSON files).

Used by the tests' accuracy layer and by ``bench/accuracy.py``; works on any truth in the contract's schema,
not only the simulator's. Definitions: normalised RMSE = RMS error / range of the truth (seed eq. 54 with the
1/n restored, ERRATA); peak error = (max estimate − max truth) / max truth (eq. 55); path RMSE = RMS of the 3-D
distance with both paths referred to the shoulder at the first common sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ROTATIONS = ("upper_arm_in_ex", "elbow_fx_es", "forearm_pn_sn")
TIMINGS = ("upper_arm_internal_rotation", "elbow_extension", "forearm_pronation")
JOINTS = ("shoulder", "elbow", "wrist")
#: the kinetic peaks scored (the ones a flag is decided on)
LOADS = ("elbow_varus_torque_nm", "shoulder_internal_rotation_torque_nm", "elbow_force_n", "shoulder_force_n")


#: What "ok" promises (docs/quality.md): a throw whose rates or loads are off by more than this must not be
#: "ok". Rotation-rate peaks and nRMSE, and the elbow-varus and shoulder-IR torque peaks, as fractions.
#: Chain timing is not in the promise yet (accelerometer bias moves a shallow onset by ~10 ms unseen).
OK_TOLERANCE = {"rate_peak": 0.05, "rate_nrmse": 0.03, "load_peak": 0.10}


def within_ok_tolerance(s: "ThrowScore") -> bool:
    """Does a scored throw meet :data:`OK_TOLERANCE` (NaNs — a lobe or load missing — count as not met)?"""
    tol = OK_TOLERANCE
    checks = [abs(s.peak_error[k]) <= tol["rate_peak"] and s.nrmse[k] <= tol["rate_nrmse"] for k in ROTATIONS]
    checks += [abs(s.load_peak_error[k]) <= tol["load_peak"] for k in LOADS[:2]]
    return all(checks)


def nrmse(estimate: np.ndarray, truth: np.ndarray) -> float:
    return float(np.sqrt(np.mean((estimate - truth) ** 2)) / (truth.max() - truth.min()))


def peak_error(estimate: np.ndarray, truth: np.ndarray) -> float:
    return float((estimate.max() - truth.max()) / truth.max())


def common_samples(t_est, t_truth) -> tuple[np.ndarray, np.ndarray]:
    """Indices into both of the samples they share (one clock: equal to 1 µs)."""
    _, ia, ib = np.intersect1d(np.round(np.asarray(t_est), 6), np.round(np.asarray(t_truth), 6),
                               return_indices=True)
    return ia, ib


@dataclass(frozen=True)
class ThrowScore:
    index: int
    coverage: float                         # share of the truth's samples the estimate also has
    nrmse: dict[str, float]
    peak_error: dict[str, float]
    timing_error_s: dict[str, dict[str, float]]   # rotation → {"start", "peak", "end"}
    path_rmse_m: dict[str, float]
    load_peak_error: dict[str, float]       # (peak estimate − peak truth) / peak truth, for LOADS


def match_throws(est: list[dict], truth: list[dict]) -> list[tuple[dict, dict]]:
    """Pair each truth throw with the estimated throw that overlaps it most (unpaired ones are dropped)."""
    pairs = []
    for tr in truth:
        overlap = [max(0.0, min(e["end_s"], tr["end_s"]) - max(e["start_s"], tr["start_s"])) for e in est]
        if overlap and max(overlap) > 0:
            pairs.append((est[int(np.argmax(overlap))], tr))
    return pairs


def score_throw(est: dict, tr: dict) -> ThrowScore:
    ia, ib = common_samples(est["time_s"], tr["time_s"])
    rot_e = {k: np.asarray(est["rotations_dps"][k])[ia] for k in ROTATIONS}
    rot_t = {k: np.asarray(tr["rotations_dps"][k])[ib] for k in ROTATIONS}
    timing = {}
    for k in TIMINGS:
        e, t = est["timing"].get(k), tr["timing"].get(k)
        timing[k] = ({p: (e[f"{p}_s"] - t[f"{p}_s"]) for p in ("start", "peak", "end")} if e and t
                     else {p: float("nan") for p in ("start", "peak", "end")})
    o_e = np.asarray(est["trajectory_m"]["shoulder"])[ia[0]]
    o_t = np.asarray(tr["trajectory_m"]["shoulder"])[ib[0]]
    path = {j: float(np.sqrt(np.mean(np.sum(((np.asarray(est["trajectory_m"][j])[ia] - o_e)
                                             - (np.asarray(tr["trajectory_m"][j])[ib] - o_t)) ** 2, axis=1))))
            for j in JOINTS}
    loads = {}
    for k in LOADS:
        pe = (est.get("kinetics") or {}).get("peaks", {}).get(k)
        pt = (tr.get("kinetics") or {}).get("peaks", {}).get(k)
        loads[k] = ((pe["value"] - pt["value"]) / pt["value"]) if pe and pt and pe.get("value") is not None \
            and pt["value"] else float("nan")
    return ThrowScore(index=int(est["index"]), coverage=ia.size / len(tr["time_s"]),
                      nrmse={k: nrmse(rot_e[k], rot_t[k]) for k in ROTATIONS},
                      peak_error={k: peak_error(rot_e[k], rot_t[k]) for k in ROTATIONS},
                      timing_error_s=timing, path_rmse_m=path, load_peak_error=loads)


def score_session(result: dict, truth: dict) -> tuple[int, int, list[ThrowScore]]:
    """(throws found, throws in the truth, scores of the matched throws)."""
    pairs = match_throws(result["throws"], truth["throws"])
    return len(result["throws"]), len(truth["throws"]), [score_throw(e, t) for e, t in pairs]
