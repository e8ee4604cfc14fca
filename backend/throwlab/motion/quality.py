"""Data quality of one throw (seed §4.1.3 Note 2, §2.3.4): dropped samples, clipping, the elbow self-check.

- Dropped samples: gaps in the time stamps (an interval longer than ``gap_factor`` × the nominal one). Short
  gaps are bridged by the core itself — the strapdown's cubic spline and the unequal-interval Simpson
  integration run on the true time stamps — up to ``max_bridge_s``; longer gaps, or any gap longer than
  ``max_gap_in_acceleration_s`` inside the acceleration phase (elbow extension start → pronation end, seed
  §4.2.4), make the throw ``bad``: the seed had to discard such trials.
- Clipping: a sensor at its range saturates and repeats its full-scale value. Without a configured range, a
  sample is clipped when its axis sits at that axis's largest magnitude in the recording, in a run of at
  least ``min_clip_run`` samples that is a flat top: the signal around it points well above it (a genuine
  peak, quantised, may repeat its top value but its neighbours bend down to it). With a configured range,
  at ``clip_fraction`` of it.
  Clipping inside the acceleration phase makes the peaks unreliable (``bad``); elsewhere it warns.
- The elbow mismatch of eq. 38 before correction: the distance between the elbow placed from the upper-arm IMU
  and from the forearm IMU, a self-check of the whole chain (alignment, attitude, integration, segment
  lengths). Above ``mismatch_warn_m`` it warns, above ``mismatch_bad_m`` the paths are not trustworthy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class QualitySettings:
    gap_factor: float = 1.5
    max_bridge_s: float = 0.05
    max_gap_in_acceleration_s: float = 0.005
    min_clip_run: int = 2
    clip_fraction: float = 0.995
    gyro_range_dps: float | None = None      # None: detect from the data
    acc_range_g: float | None = None
    mismatch_warn_m: float = 0.10
    mismatch_bad_m: float = 0.25


@dataclass(frozen=True)
class Gap:
    start_s: float
    duration_s: float
    missing: int


def find_gaps(t_s: np.ndarray, dt_nominal_s: float, gap_factor: float) -> tuple[Gap, ...]:
    """Gaps in the time stamps (N,): intervals longer than ``gap_factor × dt_nominal_s``."""
    dt = np.diff(t_s)
    idx = np.flatnonzero(dt > gap_factor * dt_nominal_s)
    return tuple(Gap(float(t_s[i]), float(dt[i]), int(round(dt[i] / dt_nominal_s)) - 1) for i in idx)


def _lsb(col: np.ndarray) -> float:
    """The quantisation step of one axis: its smallest non-zero sample-to-sample change."""
    d = np.abs(np.diff(col))
    d = d[d > 0]
    return float(d.min()) if d.size else 0.0


def _flat_top(a: np.ndarray, s: int, e: int, plateau: float, lsb: float) -> bool:
    """Is the run a[s:e] at ``plateau`` a cut-off top? A parabola through up to 3 samples on each side
    (the run excluded) peaks well above the plateau when the signal was cut; a genuine, quantised smooth
    peak has its vertex within a few steps of it."""
    idx = np.r_[max(0, s - 3):s, e:min(a.size, e + 3)]
    if idx.size < 4:
        return True  # at the record's edge: nothing to judge by, count it
    c2, c1, c0 = np.polyfit(idx - 0.5 * (s + e - 1), a[idx], 2)
    vertex = c0 - c1 * c1 / (4 * c2) if c2 < 0 else np.inf
    return bool(vertex > plateau + max(5 * lsb, 2e-3 * plateau))


def clipped_mask(x: np.ndarray, full_scale: float | None, min_run: int, clip_fraction: float) -> np.ndarray:
    """(N,) True where any axis of ``x`` (N, 3) is at full scale (see module docstring).

    full_scale: the sensor's range in x's units, or None to detect it from the data: a run of at least
    ``min_run`` samples at the axis's largest magnitude that is a flat top (:func:`_flat_top`).
    """
    a = np.abs(x)
    if full_scale is not None:
        return (a >= clip_fraction * full_scale).any(axis=1)
    mask = np.zeros(x.shape[0], dtype=bool)
    for k in range(x.shape[1]):  # three axes and a few runs, not samples
        peak = a[:, k].max()  # one column at a time: a.max(axis=0) on (N, 3) is ~20× slower
        col = a[:, k] >= peak * (1.0 - 1e-9)
        if peak == 0 or col.sum() < min_run:
            continue
        lsb = _lsb(x[:, k])
        d = np.diff(np.concatenate([[0], col.view(np.int8), [0]]))
        for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            if e - s >= min_run and _flat_top(a[:, k], s, e, peak, lsb):
                mask[s:e] = True
    return mask


def runs_s(t_s: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """[(start_s, end_s)] of the True runs of ``mask`` on ``t_s``."""
    d = np.diff(np.concatenate([[0], mask.view(np.int8), [0]]))
    return [(float(t_s[s]), float(t_s[e - 1])) for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]
