"""Two IMU recordings on one clock: the instants both sensors hold, or the forearm interpolated.

Real wireless IMUs lose samples independently, start a little late and stop a little early, so the two files of
a session rarely have the same rows. :func:`on_one_clock` puts them on one time base (the upper arm's times):

- **Overlap.** Both are trimmed to the time both recorded. A sensor may start up to
  ``ClockSettings.max_unshared_s`` (10 s) after the other or stop that much before it (a warning says which
  file and how much was cut); more than that is a sensor that missed part of the session (stopped mid-session,
  or started after the alignment trial) and is refused, as are two files that do not overlap at all and two
  different sample rates (median intervals more than ``rate_tolerance``, 1 %, apart).
- **One clock** (``mode == "exact"``): when most time stamps of the first ``decide_samples`` (200) samples of
  each sensor in the overlap match to within ``max(min_tolerance_s, tolerance_fraction × interval)`` (1 µs,
  1e-3 of the sample interval), samples are paired on equal times. An instant only one sensor holds (the other
  lost its sample) is left out: the gap stays visible in the common time base, where the analysis bridges it
  on the true stamps (cubic spline, unequal-interval Simpson) and the quality checks judge where it falls.
  Samples that match nothing although the other sensor has no gap there are stamps off the common clock; more
  than ``max_off_clock_fraction`` (1 %) of a sensor's samples like that is refused (the clocks part ways).
- **Separate clocks, same rate** (``mode == "interpolated"``; a gateway stamping each sample on arrival): the
  forearm is interpolated linearly onto the upper arm's times, never across a forearm gap (an interval over
  ``max_gap_factor`` = 1.5 × its usual one): an upper-arm sample inside one is left out.
- **Magnetometer**: kept only when both sensors have one (readers refuse a bundle with one only).

The decision and the pairing/interpolation primitives (:func:`decide_clock`, :func:`pair_same_instants`,
:func:`interpolate_onto`) are shared with the live stream's assembler (:mod:`throwlab.live.assemble`), so a
live session and an upload of the same samples give the same recording. Pure and vectorised: no I/O, no
per-sample Python loops; the inputs are never modified.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import AnalysisError
from .recording import ArmRecording, ImuRecording

EXACT = "exact"
INTERPOLATED = "interpolated"


@dataclass(frozen=True)
class ClockSettings:
    """How two recordings are put on one clock (defaults documented in the module docstring).

    Attributes:
        tolerance_fraction: two stamps within this fraction of the sample interval are one instant (1e-3).
        min_tolerance_s: ... but never less than this, s (1 µs: the live protocol's resolution).
        decide_samples: the first this many samples of each sensor in the overlap decide "exact" (at least
            half of them pair up) or "interpolated" (200).
        max_gap_factor: interpolation never bridges a forearm interval longer than this × its usual one (1.5).
        rate_tolerance: the two median sample intervals may differ by this fraction (0.01).
        max_unshared_s: one sensor may start after, or stop before, the other by at most this, s (10).
        max_off_clock_fraction: at most this fraction of a sensor's samples in the overlap may match no sample
            of the other where the other has no gap (0.01); more is two clocks, not lost samples.
    """

    tolerance_fraction: float = 1e-3
    min_tolerance_s: float = 1e-6
    decide_samples: int = 200
    max_gap_factor: float = 1.5
    rate_tolerance: float = 0.01
    max_unshared_s: float = 10.0
    max_off_clock_fraction: float = 0.01


class ClockError(AnalysisError):
    """Two recordings that cannot be put on one clock.

    Attributes:
        file: the name (from ``names``) of the recording the problem is found in.
        sample: 0-based index of the sample concerned in that recording, or None (e.g. different rates).
        reason: what is wrong, in a coach's words.
    """

    def __init__(self, file: str, reason: str, sample: int | None = None) -> None:
        self.file, self.reason, self.sample = file, reason, sample
        super().__init__(f"{file}: {reason}")

    def __reduce__(self):
        return (type(self), (self.file, self.reason, self.sample))


@dataclass(frozen=True)
class ClockDecision:
    """mode: "exact" | "interpolated"; tolerance_s: stamps this close are one instant; interval_s,
    fa_interval_s: the median sample intervals of the upper arm and forearm over the deciding samples, s."""

    mode: str
    tolerance_s: float
    interval_s: float
    fa_interval_s: float


@dataclass(frozen=True)
class SensorClock:
    """One sensor's side of :class:`ClockReport`.

    Attributes:
        name: the file name as given.
        n_samples: samples in the recording.
        interval_s: median sample interval, s.
        t_first_s, t_last_s: its first and last time stamp, s.
        cut_start, cut_end: its samples before / after the time both sensors recorded, left out.
        lost: samples its own stream lacks inside the overlap (gaps of more than ``max_gap_factor``
            intervals, each counted as round(gap / interval) − 1 samples); gaps: how many such gaps.
        unpaired: its samples inside the overlap left out for want of a partner: "exact": no sample of the
            other at the same instant; "interpolated": upper-arm samples inside a forearm gap (0 for the
            forearm). off_clock: those of them where the other sensor has no gap (stamps off the common clock).
    """

    name: str
    n_samples: int
    interval_s: float
    t_first_s: float
    t_last_s: float
    cut_start: int
    cut_end: int
    lost: int
    gaps: int
    unpaired: int
    off_clock: int


@dataclass(frozen=True)
class ClockReport:
    """What :func:`on_one_clock` did.

    Attributes:
        mode: "exact" (one clock, paired on equal times) or "interpolated" (forearm onto the upper arm's times).
        n_samples: instants on the common clock.
        t_start_s, t_end_s: the first and last common instant, s.
        tolerance_s: stamps this close were taken as one instant.
        upper_arm, forearm: per sensor (see :class:`SensorClock`).
        warnings: what was cut or left out, in a coach's words (empty when the files matched row for row).
    """

    mode: str
    n_samples: int
    t_start_s: float
    t_end_s: float
    tolerance_s: float
    upper_arm: SensorClock
    forearm: SensorClock
    warnings: tuple[str, ...]


# ------------------------------------------------------------------------------------ shared primitives


def median_interval(t_s: np.ndarray) -> float:
    """Median sample interval (s) of (N,) strictly increasing times (N ≥ 2)."""
    return float(np.median(np.diff(t_s)))


def decide_clock(t_upper: np.ndarray, t_forearm: np.ndarray, settings: ClockSettings = ClockSettings(),
                 final: bool = True) -> ClockDecision | None:
    """Exact pairing or interpolation, from the first samples both sensors recorded.

    The deciding samples are the first ``settings.decide_samples`` of each sensor from the later of the two
    first stamps on (fewer when a sensor has fewer there). A growing stream calls this with ``final=False``
    until both sensors have that many, so however it is chunked it decides on exactly the samples a whole
    file would be decided on.

    Args:
        t_upper, t_forearm: (N,), (M,) strictly increasing times, s (a prefix of each stream is enough).
        settings: see :class:`ClockSettings`.
        final: nothing more will come (decide on what there is).

    Returns:
        The decision, or None: not enough samples yet (``final=False``), or fewer than 2 of either in the
        overlap.
    """
    if not (t_upper.size and t_forearm.size):
        return None
    start = max(float(t_upper[0]), float(t_forearm[0]))
    tu = t_upper[int(np.searchsorted(t_upper, start, side="left")):]
    tf = t_forearm[int(np.searchsorted(t_forearm, start, side="left")):]
    n = settings.decide_samples
    if not final and min(tu.size, tf.size) < n:
        return None
    n = min(n, tu.size, tf.size)
    if n < 2:
        return None
    tu, tf = tu[:n], tf[:n]
    interval = median_interval(tu)
    tol = same_instant_tolerance(interval, settings)
    iu, _ = pair_same_instants(tu, tf, tol)
    mode = EXACT if iu.size >= n // 2 else INTERPOLATED
    return ClockDecision(mode, tol, interval, median_interval(tf))


def same_instant_tolerance(interval_s: float, settings: ClockSettings = ClockSettings()) -> float:
    """Two stamps at most this far apart (s) are one instant: max(min_tolerance_s, fraction × interval_s)."""
    return max(settings.min_tolerance_s, settings.tolerance_fraction * interval_s)


def pair_same_instants(t_a: np.ndarray, t_b: np.ndarray, tol_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The samples two recordings share: each of ``t_a`` with its nearest of ``t_b``, if within ``tol_s``.

    Args:
        t_a, t_b: (N,), (M,) strictly increasing times, s; ``tol_s`` well below half the sample interval.

    Returns:
        (ia, ib): (K,) int64 increasing indices into ``t_a`` and ``t_b`` of the pairs (one-to-one).
    """
    if not (t_a.size and t_b.size):
        return np.empty(0, np.int64), np.empty(0, np.int64)
    j = np.searchsorted(t_b, t_a)
    lo, hi = np.clip(j - 1, 0, t_b.size - 1), np.clip(j, 0, t_b.size - 1)
    d_lo, d_hi = np.abs(t_a - t_b[lo]), np.abs(t_b[hi] - t_a)
    nearest = np.where(d_hi < d_lo, hi, lo)
    ok = np.minimum(d_lo, d_hi) <= tol_s
    ia, ib = np.flatnonzero(ok), nearest[ok]
    if ib.size > 1 and not (ib[1:] > ib[:-1]).all():  # two of t_a within tol of one t_b: keep the first
        keep = np.concatenate([[True], ib[1:] > np.maximum.accumulate(ib)[:-1]])
        ia, ib = ia[keep], ib[keep]
    return ia.astype(np.int64), ib.astype(np.int64)


def interpolate_onto(t_s: np.ndarray, src_t_s: np.ndarray, src_values: np.ndarray, src_interval_s: float,
                     max_gap_factor: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """Values of a recording linearly interpolated at other times, never across one of its gaps.

    Args:
        t_s: (N,) increasing times to interpolate at, s.
        src_t_s: (M,) strictly increasing times of the source, s.
        src_values: (M, k) the source's values.
        src_interval_s: the source's usual sample interval, s.
        max_gap_factor: an interval of the source longer than this × ``src_interval_s`` is a gap.

    Returns:
        (ok, values): (N,) bool, False where ``t_s`` is before the source's first stamp, after its last or
        inside one of its gaps; (N, k) the interpolated values (meaningless where not ok).
    """
    m = src_t_s.size
    j = np.searchsorted(src_t_s, t_s, side="right") - 1        # src[j] ≤ t < src[j + 1] (or t == src[-1])
    ok = (j >= 0) & (t_s <= (src_t_s[-1] if m else -np.inf))
    if m < 2:
        ok &= t_s == (src_t_s[0] if m else np.nan)
        return ok, np.repeat(src_values[:1], t_s.size, axis=0) if m else np.empty((t_s.size,) + src_values.shape[1:])
    j = np.clip(j, 0, m - 2)
    t0, t1 = src_t_s[j], src_t_s[j + 1]
    ok &= (t1 - t0) <= max_gap_factor * src_interval_s
    w = ((t_s - t0) / (t1 - t0))[:, None]
    return ok, src_values[j] * (1 - w) + src_values[j + 1] * w


# ------------------------------------------------------------------------------------------ the whole


def on_one_clock(upper: ImuRecording, forearm: ImuRecording,
                 names: tuple[str, str] = ("upper_arm.csv", "forearm.csv"),
                 settings: ClockSettings = ClockSettings()) -> tuple[ArmRecording, ClockReport]:
    """Put the two IMUs of one arm on one clock (see the module docstring for the rules).

    Args:
        upper, forearm: each sensor's own recording (times strictly increasing, s; any number of rows).
        names: the two files' names, for messages and the report.
        settings: see :class:`ClockSettings`.

    Returns:
        (recording, report): both IMUs at the same instants, ``t_s`` the upper arm's stamps (the forearm's
        values paired or interpolated onto them; magnetometer only when both have one), new arrays or
        views of the inputs; and what was cut or left out (:class:`ClockReport`).

    Raises:
        ClockError (an AnalysisError, naming the file and the sample): fewer than 2 samples in a recording,
            different sample rates, no overlap, a sensor that starts or stops more than ``max_unshared_s``
            before the other, stamps that leave the common clock, fewer than 2 common instants.
    """
    recs = (upper, forearm)
    for rec, name in zip(recs, names):
        if rec.n_samples < 2:
            raise ClockError(name, f"only {rec.n_samples} sample(s); a recording needs at least 2")
    tu, tf = upper.t_s, forearm.t_s
    dt_u, dt_f = median_interval(tu), median_interval(tf)
    if abs(dt_f - dt_u) > settings.rate_tolerance * dt_u:
        raise ClockError(names[1], f"samples at {1 / dt_f:.4g} Hz but {names[0]} at {1 / dt_u:.4g} Hz (median "
                                   f"intervals {dt_f * 1e3:.4g} ms and {dt_u * 1e3:.4g} ms); both sensors must "
                                   f"sample at the same rate (within {settings.rate_tolerance:.0%})")
    _check_overlap(tu, tf, names, settings)

    decision = decide_clock(tu, tf, settings)
    tol = decision.tolerance_s if decision is not None else same_instant_tolerance(dt_u, settings)
    mode = decision.mode if decision is not None else EXACT
    start, end = max(tu[0], tf[0]), min(tu[-1], tf[-1])
    # each sensor's samples within the time both recorded (stamps within tol of its ends count as inside)
    spans = [(int(np.searchsorted(t, start - tol, side="left")), int(np.searchsorted(t, end + tol, side="right")))
             for t in (tu, tf)]
    has_mag = upper.has_mag and forearm.has_mag

    if mode == EXACT:
        iu, jf = pair_same_instants(tu, tf, tol)
        rec = _take_pairs(upper, forearm, iu, jf, has_mag)
        unpaired = [spans[0][1] - spans[0][0] - iu.size, spans[1][1] - spans[1][0] - jf.size]
        off_clock = [_off_clock(tu, iu, spans[0], tf, dt_f, settings), _off_clock(tf, jf, spans[1], tu, dt_u, settings)]
        for k in (1, 0):  # the forearm first: it is the one compared with the upper arm's clock
            n_in = spans[k][1] - spans[k][0]
            if off_clock[k][0] > settings.max_off_clock_fraction * n_in:
                raise _off_clock_error(k, off_clock[k], n_in, recs, names, tol)
        off = [o[0] for o in off_clock]
    else:
        i0, i1 = spans[0]
        fa_cols = [forearm.gyr_rps, forearm.acc_mps2] + ([forearm.mag_ut] if has_mag else [])
        ok, vals = interpolate_onto(tu[i0:i1], tf, np.column_stack(fa_cols), decision.fa_interval_s,
                                    settings.max_gap_factor)
        iu = np.flatnonzero(ok) + i0
        rec = ArmRecording(_take(upper, iu, has_mag),
                           ImuRecording(tu[iu], vals[ok, 0:3], vals[ok, 3:6], vals[ok, 6:9] if has_mag else None))
        unpaired, off = [int((~ok).sum()), 0], [0, 0]

    if rec.upper_arm.n_samples < 2:
        raise ClockError(names[1], f"fewer than 2 samples at the same instants as {names[0]} "
                                   f"({rec.upper_arm.n_samples}); both sensors must be recorded on one clock")
    sensors = []
    for k, (t, dt) in enumerate(((tu, dt_u), (tf, dt_f))):
        a, b = spans[k]
        lost, gaps = _own_gaps(t[a:b], dt, settings.max_gap_factor)
        sensors.append(SensorClock(names[k], int(t.size), dt, float(t[0]), float(t[-1]), a, int(t.size - b),
                                   lost, gaps, int(unpaired[k]), int(off[k])))
    report = ClockReport(mode, rec.upper_arm.n_samples, float(rec.t_s[0]), float(rec.t_s[-1]), tol,
                         sensors[0], sensors[1], _warnings(mode, sensors, rec.upper_arm.n_samples, tu, tf, spans,
                                                           has_mag, recs))
    return rec, report


def _check_overlap(tu: np.ndarray, tf: np.ndarray, names: tuple[str, str], settings: ClockSettings) -> None:
    """No overlap, or one sensor starting / stopping more than ``max_unshared_s`` apart from the other."""
    ts = (tu, tf)
    late = 1 if tf[0] > tu[0] else 0       # the one that starts later
    early = 1 if tf[-1] < tu[-1] else 0    # the one that stops earlier
    if ts[late][0] > ts[1 - late][-1]:
        raise ClockError(names[late], f"starts at {_s(ts[late][0])} s, after {names[1 - late]} ends "
                                      f"({_s(ts[1 - late][-1])} s): the two files do not overlap in time; both "
                                      f"sensors must record the same session", sample=0)
    limit = settings.max_unshared_s
    if ts[early][-1] < ts[1 - early][-1] - limit:
        raise ClockError(names[early], f"stops at {_s(ts[early][-1])} s but {names[1 - early]} goes on to "
                                       f"{_s(ts[1 - early][-1])} s: the sensor stopped mid-session (battery, "
                                       f"radio, strap?); one sensor may stop at most {limit:g} s before the other",
                         sample=int(ts[early].size - 1))
    if ts[late][0] > ts[1 - late][0] + limit:
        raise ClockError(names[late], f"starts at {_s(ts[late][0])} s but {names[1 - late]} at "
                                      f"{_s(ts[1 - late][0])} s: the sensor missed the start of the session (the "
                                      f"alignment trial); one sensor may start at most {limit:g} s after the other",
                         sample=0)


def _take(imu: ImuRecording, idx: np.ndarray, has_mag: bool, t_s: np.ndarray | None = None) -> ImuRecording:
    """Rows ``idx`` of ``imu`` (a view when they are one contiguous run), times ``t_s`` if given."""
    if idx.size and idx[-1] - idx[0] + 1 == idx.size:
        sl = slice(int(idx[0]), int(idx[-1]) + 1)
        pick = lambda a: a[sl]  # noqa: E731
    else:
        pick = lambda a: a[idx]  # noqa: E731
    return ImuRecording(pick(imu.t_s) if t_s is None else t_s, pick(imu.gyr_rps), pick(imu.acc_mps2),
                        pick(imu.mag_ut) if has_mag else None)


def _take_pairs(upper: ImuRecording, forearm: ImuRecording, iu: np.ndarray, jf: np.ndarray,
                has_mag: bool) -> ArmRecording:
    ua = _take(upper, iu, has_mag)
    return ArmRecording(ua, _take(forearm, jf, has_mag, t_s=ua.t_s))


def _off_clock(t: np.ndarray, paired: np.ndarray, span: tuple[int, int], t_other: np.ndarray, dt_other: float,
               settings: ClockSettings) -> tuple[int, int]:
    """(how many, first index) of the unpaired samples of ``t`` inside ``span`` where the other sensor has no
    gap (the interval of ``t_other`` around them is a usual one); first index −1 when none."""
    a, b = span
    unpaired = np.ones(b - a, bool)
    inside = paired[(paired >= a) & (paired < b)] - a
    unpaired[inside] = False
    idx = np.flatnonzero(unpaired) + a
    if not idx.size:
        return 0, -1
    j = np.clip(np.searchsorted(t_other, t[idx]), 1, t_other.size - 1)
    no_gap = (t_other[j] - t_other[j - 1]) <= settings.max_gap_factor * dt_other
    off = idx[no_gap]
    return int(off.size), int(off[0]) if off.size else -1


def _off_clock_error(k: int, off: tuple[int, int], n_in: int, recs: tuple[ImuRecording, ImuRecording],
                     names: tuple[str, str], tol: float) -> ClockError:
    count, i = off
    t, t_other = recs[k].t_s, recs[1 - k].t_s
    j = int(np.clip(np.searchsorted(t_other, t[i]), 0, t_other.size - 1))
    if j > 0 and abs(t_other[j - 1] - t[i]) < abs(t_other[j] - t[i]):
        j -= 1
    other = names[1 - k]
    return ClockError(names[k], f"time {float(t[i])!r} s does not match {other} (nearest {float(t_other[j])!r} s), "
                                f"and {count} of its {n_in} samples in the time both recorded ({count / n_in:.1%}) "
                                f"have no {other} sample at the same time where {other} lost none: both files "
                                f"must share one clock (the same times within {tol:.3g} s, except where a sensor "
                                f"lost samples)", sample=i)


def _own_gaps(t: np.ndarray, dt: float, max_gap_factor: float) -> tuple[int, int]:
    """(samples lost, gaps) in (N,) times with usual interval ``dt``."""
    if t.size < 2:
        return 0, 0
    d = np.diff(t)
    gap = d[d > max_gap_factor * dt]
    return int(np.maximum(np.round(gap / dt) - 1, 1).sum()), int(gap.size)


def _warnings(mode: str, sensors: list[SensorClock], n: int, tu: np.ndarray, tf: np.ndarray,
              spans: list[tuple[int, int]], has_mag: bool, recs: tuple[ImuRecording, ImuRecording]) -> tuple[str, ...]:
    out = []
    ts = (tu, tf)
    names = [s.name for s in sensors]
    for k, s in enumerate(sensors):
        other = names[1 - k]
        if s.cut_start:
            cut = float(ts[k][spans[k][0]] - ts[k][0])
            out.append(f"{other} starts {_s(ts[1 - k][0] - ts[k][0])} s after {names[k]}: the first {_s(cut)} s of "
                       f"{names[k]} ({s.cut_start} samples) left out")
        if s.cut_end:
            cut = float(ts[k][-1] - ts[k][spans[k][1] - 1])
            out.append(f"{other} stops {_s(ts[k][-1] - ts[1 - k][-1])} s before {names[k]}: the last {_s(cut)} s of "
                       f"{names[k]} ({s.cut_end} samples) left out")
    if mode == INTERPOLATED:
        gap = f"; {sensors[0].unpaired} {names[0]} samples inside {names[1]}'s gaps left out" \
            if sensors[0].unpaired else ""
        out.append(f"{names[0]} and {names[1]} are stamped by separate clocks (no common time stamps): {names[1]} "
                   f"is interpolated linearly onto {names[0]}'s times{gap}")
    elif sensors[0].unpaired or sensors[1].unpaired:
        parts = [f"{s.name} lost {s.lost} in {s.gaps} gap{'s' if s.gaps != 1 else ''}" for s in sensors]
        out.append(f"the sensors lost samples at different instants ({', '.join(parts)}); in each gap the other "
                   f"sensor's samples are left out too: {n} instants on the common clock, the gaps bridged "
                   f"(and judged per throw) by the analysis")
        for s in sensors:
            if s.off_clock:
                out.append(f"{s.name}: {s.off_clock} sample(s) off the common clock (no sample of the other sensor "
                           f"at that time, although it lost none there) left out")
    if (recs[0].has_mag or recs[1].has_mag) and not has_mag:
        with_mag = names[0] if recs[0].has_mag else names[1]
        out.append(f"only {with_mag} has a magnetometer: ignored (the heading comes from the gyroscopes)")
    return tuple(out)


def _s(t: float) -> str:
    """A time for messages: 3 decimals, trailing zeros dropped but one (45.2, 120.0, 0.174)."""
    text = f"{float(t):.3f}".rstrip("0")
    return text + "0" if text.endswith(".") else text
