"""Kinematic-chain timing (seed §4.2.4, Fig. 39): for each rotation, the positive lobe around its largest
peak in the throw — start and end at the zero crossings, interpolated linearly between samples, the
peak's time and value. A lobe that is still positive at the window's edge starts (ends) there and says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Lobe:
    """One rotation's positive lobe. Times in session seconds, peak in °/s."""

    start_s: float
    end_s: float
    peak_s: float
    peak_dps: float
    open_start: bool = False   # no zero crossing before the peak inside the window
    open_end: bool = False     # no zero crossing after the peak inside the window


def positive_lobe(t_s: np.ndarray, rate_dps: np.ndarray) -> Lobe | None:
    """The positive lobe around the largest value of ``rate_dps`` (N,) on ``t_s`` (N,); None if the rate
    is never positive."""
    i = int(np.argmax(rate_dps))
    if rate_dps[i] <= 0:
        return None
    nonpos_before = np.flatnonzero(rate_dps[:i] <= 0)
    nonpos_after = np.flatnonzero(rate_dps[i:] <= 0)
    if nonpos_before.size:
        j = int(nonpos_before[-1])
        r0, r1 = rate_dps[j], rate_dps[j + 1]
        t0 = t_s[j] + (t_s[j + 1] - t_s[j]) * (-r0) / (r1 - r0)
    else:
        t0 = t_s[0]
    if nonpos_after.size:
        j = i + int(nonpos_after[0])
        r0, r1 = rate_dps[j - 1], rate_dps[j]
        t1 = t_s[j - 1] + (t_s[j] - t_s[j - 1]) * r0 / (r0 - r1)
    else:
        t1 = t_s[-1]
    return Lobe(float(t0), float(t1), float(t_s[i]), float(rate_dps[i]),
                open_start=not nonpos_before.size, open_end=not nonpos_after.size)
