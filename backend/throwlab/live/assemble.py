"""From parsed protocol batches to one growing two-sensor recording on a single time base.

Used by the online analysis (:class:`throwlab.live.session.LiveAnalyzer`) and by the bundle reader for a
stored stream (``live_stream.txt``), so a live session and its re-analysis see exactly the same samples.

- **Pairing**: the analysis needs both IMUs at the same instants. The decision and the pairing are the
  upload's (:mod:`throwlab.motion.clock`), so a live session and an upload of the same samples give the same
  recording: from the first ``decide_samples`` samples of each sensor after the later first stamp
  (:func:`~throwlab.motion.clock.decide_clock`), samples are paired on equal times (within
  ``max(1 µs, 1e-3 × the interval)``; ``mode == "exact"``) — the protocol asks for one clock. A sample is held
  back until the other sensor has gone past its time; one whose partner never came (a line lost or rejected)
  is dropped and counted in ``unpaired``. Sensors on separate clocks (a gateway stamping each on arrival): when
  fewer than half of the deciding samples pair up, the forearm is instead interpolated linearly onto the upper
  arm's times (``mode == "interpolated"``); an upper-arm sample inside a forearm gap (an interval over 1.5×
  the forearm's usual one) is dropped rather than bridged, so the gap stays visible to the quality checks.
- **Clock restarts**: a device that restarts (unplugged and plugged back) starts its clock again. The
  parser then lets a sensor's time go back (``ParseStats.clock_restarts``); here the new epoch is shifted to
  start at the first whole second at least ``restart_gap_s`` after the latest time seen, the same shift for
  both sensors, so session time keeps increasing and the break shows up as a gap.
- **Magnetometer**: kept only when both sensors send it (the analysis uses it for both or neither).

Pure and vectorised: a batch costs a few numpy calls, whatever its size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from throwlab.motion.clock import (
    EXACT,
    ClockDecision,
    ClockSettings,
    decide_clock,
    interpolate_onto,
    pair_same_instants,
)
from throwlab.motion.recording import ArmRecording, ImuRecording

from .protocol import ParsedBatch, SensorSamples

#: Columns of the stored rows: t, then per sensor gyr (3), acc (3), mag (3).
_UA, _FA = slice(1, 10), slice(10, 19)


class _Rows:
    """An amortised-growth (N, k) float array (appends are O(new rows))."""

    def __init__(self, k: int, capacity: int = 4096) -> None:
        self._a = np.empty((capacity, k))
        self.n = 0

    def extend(self, rows: np.ndarray) -> None:
        need = self.n + rows.shape[0]
        if need > self._a.shape[0]:
            grown = np.empty((max(need, 2 * self._a.shape[0]), self._a.shape[1]))
            grown[:self.n] = self._a[:self.n]
            self._a = grown
        self._a[self.n:need] = rows
        self.n = need

    @property
    def view(self) -> np.ndarray:
        return self._a[:self.n]


def _rows(s: SensorSamples) -> np.ndarray:
    """(N, 10): t, gyr, acc, mag (NaN without a magnetometer)."""
    mag = s.mag_ut if s.mag_ut is not None else np.full((s.n_samples, 3), np.nan)
    return np.column_stack([s.t_s, s.gyr_rps, s.acc_mps2, mag])


@dataclass(frozen=True)
class AssemblyStats:
    """paired: samples on the common time base; unpaired: samples dropped for want of the other sensor's
    sample at the same time (per sensor); restarts: clock restarts bridged."""

    paired: int
    unpaired: dict[str, int]
    restarts: int


class StreamAssembler:
    """Feed :class:`~throwlab.live.protocol.ParsedBatch` objects; read the paired recording so far."""

    def __init__(self, restart_gap_s: float = 1.0, clock: ClockSettings = ClockSettings()) -> None:
        self.restart_gap_s = restart_gap_s
        self.clock = clock
        self.mode: str | None = None                               # "exact" | "interpolated", once decided
        self._decision: ClockDecision | None = None
        self._store = _Rows(19)
        self._pending = [np.empty((0, 10)), np.empty((0, 10))]   # per sensor: rows not yet paired
        self._last_t = [-np.inf, -np.inf]                          # per sensor, device clock, current epoch
        self._epoch = [0, 0]
        self._offsets = [0.0]                                      # session time = device time + offset
        self._max_t = -np.inf                                      # latest session time seen (either sensor)
        self._unpaired = [0, 0]
        self._has_mag: bool | None = None

    # -------------------------------------------------------------------------------------------- input

    def add(self, batch: ParsedBatch) -> int:
        """Take a batch; returns how many paired samples it added."""
        for k, s in enumerate((batch.upper_arm, batch.forearm)):
            if s.n_samples:
                self._pending[k] = np.concatenate([self._pending[k], self._session_time(k, _rows(s))])
        return self._pair()

    def finish(self) -> int:
        """The stream is over: pair what is held back for the clock decision (a stream shorter than
        ``decide_samples``). Returns how many paired samples that added."""
        return self._pair(final=True)

    def _pair(self, final: bool = False) -> int:
        if not (self._pending[0].shape[0] and self._pending[1].shape[0]):
            return 0
        if self.mode is None and not self._decide(final):
            return 0
        rows = self._pair_exact() if self.mode == EXACT else self._pair_interpolated()
        if rows is None or not rows.shape[0]:
            return 0
        if self._store.n and rows[0, 0] <= self._store.view[-1, 0]:  # cannot happen with a well-formed epoch
            rows = rows[rows[:, 0] > self._store.view[-1, 0]]
        self._store.extend(rows)
        if self._has_mag is None:
            self._has_mag = bool(np.isfinite(rows[0, 7:10]).all() and np.isfinite(rows[0, 16:19]).all())
        return int(rows.shape[0])

    def _decide(self, final: bool = False) -> bool:
        """Exact pairing or interpolation, decided as an upload of the same samples decides it
        (:func:`~throwlab.motion.clock.decide_clock`: the same decision however the stream is chunked; at
        the end of a shorter stream, from what there is)."""
        d = decide_clock(self._pending[0][:, 0], self._pending[1][:, 0], self.clock, final=final)
        if d is None:
            return False
        self._decision, self.mode = d, d.mode
        return True

    def _pair_exact(self) -> np.ndarray | None:
        """Pairs among the held-back samples; a sample without a partner is dropped once the other sensor
        is more than the tolerance past its time (a partner can no longer come)."""
        ua, fa = self._pending
        tol = self._decision.tolerance_s
        cutoff = min(ua[-1, 0], fa[-1, 0]) - tol
        iu, jf = pair_same_instants(ua[:, 0], fa[:, 0], tol)
        for k, (p, idx) in enumerate(((ua, iu), (fa, jf))):
            left = np.ones(p.shape[0], bool)
            left[idx] = False
            gone = left & (p[:, 0] < cutoff)
            self._unpaired[k] += int(gone.sum())
            self._pending[k] = p[left & ~gone]
        if not iu.size:
            return None
        return np.column_stack([ua[iu, 0], ua[iu, 1:], fa[jf, 1:]])

    def _pair_interpolated(self) -> np.ndarray | None:
        ua, fa = self._pending
        ready = ua[ua[:, 0] <= fa[-1, 0]]
        self._pending[0] = ua[ready.shape[0]:]
        t = ready[:, 0]
        ok, vals = interpolate_onto(t, fa[:, 0], fa[:, 1:], self._decision.fa_interval_s,
                                    self.clock.max_gap_factor)
        self._unpaired[0] += int((~ok).sum())
        if ready.shape[0]:  # keep the forearm rows still needed to interpolate later samples
            self._pending[1] = fa[max(0, int(np.searchsorted(fa[:, 0], t[-1], side="right")) - 1):]
        if not ok.any():
            return None
        return np.column_stack([t[ok], ready[ok, 1:], vals[ok]])

    def _session_time(self, k: int, rows: np.ndarray) -> np.ndarray:
        """Rows of sensor k with device time turned into session time (a clock restart starts an epoch)."""
        t = rows[:, 0]
        prev = np.concatenate([[self._last_t[k]], t[:-1]])
        restarts = np.flatnonzero(t <= prev)           # only after a clock restart (the parser checks order)
        out = rows.copy()
        bounds = np.unique(np.concatenate([[0], restarts, [t.size]]))
        for a, b in zip(bounds[:-1], bounds[1:]):     # one pass per epoch in this batch (almost always one)
            if a in restarts:
                self._epoch[k] += 1
                if self._epoch[k] == len(self._offsets):  # the first sensor into an epoch fixes its offset
                    # whole seconds: the same offset however the stream was chunked
                    self._offsets.append(float(np.ceil(self._max_t + self.restart_gap_s)) - t[a])
            out[a:b, 0] = t[a:b] + self._offsets[self._epoch[k]]
        self._last_t[k] = t[-1]
        if out.shape[0]:
            self._max_t = max(self._max_t, float(out[-1, 0]))
        return out

    # ------------------------------------------------------------------------------------------- output

    @property
    def n_samples(self) -> int:
        return self._store.n

    @property
    def stats(self) -> AssemblyStats:
        return AssemblyStats(self._store.n, {"upper_arm": self._unpaired[0], "forearm": self._unpaired[1]},
                             len(self._offsets) - 1)

    def t_s(self) -> np.ndarray:
        """(N,) session times of the paired samples (a view)."""
        return self._store.view[:, 0]

    def recording(self, i0: int = 0, i1: int | None = None) -> ArmRecording:
        """Paired samples ``i0:i1`` as an ArmRecording (views of the store: valid until the next ``add``)."""
        v = self._store.view[i0:i1]
        mag = bool(self._has_mag)

        def imu(cols: slice) -> ImuRecording:
            c = v[:, cols]
            return ImuRecording(v[:, 0], c[:, 0:3], c[:, 3:6], c[:, 6:9] if mag else None)

        return ArmRecording(imu(_UA), imu(_FA))


def assemble(batches: list[ParsedBatch] | tuple[ParsedBatch, ...], restart_gap_s: float = 1.0
             ) -> tuple[ArmRecording, AssemblyStats]:
    """A whole stored stream's batches → the paired recording (copies) and what pairing dropped."""
    a = StreamAssembler(restart_gap_s)
    for b in batches:
        a.add(b)
    a.finish()
    rec = a.recording()
    copy = lambda i: ImuRecording(i.t_s.copy(), i.gyr_rps.copy(), i.acc_mps2.copy(),  # noqa: E731
                                  None if i.mag_ut is None else i.mag_ut.copy())
    return ArmRecording(copy(rec.upper_arm), copy(rec.forearm)), a.stats
