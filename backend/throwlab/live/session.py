"""Online analysis of a live session: samples arrive in batches, each throw is analysed as soon as the still
period after it is long enough, by the same pipeline as an upload (``analyze_session``).

Pure (no I/O): the caller feeds :class:`~throwlab.live.protocol.ParsedBatch` objects (from a serial port or
a websocket) and stores or pushes the throws it gets back; raw bytes are the caller's to keep verbatim.

How a throw is found online: the forearm's angular speed passing ``throw_min_peak_dps`` arms the detector;
from then on, every ``check_every_s`` of new data, the protocol layout is computed on the recording so far
(the two sensors paired on their shared clock) and a throw is complete when the still window after it is at
least twice the analysis window margin long — then its analysis window is the same as an upload's, so the
numbers agree with analysing the whole file afterwards (the bias averaging window of the after-still is
shorter, a sub-percent difference). Throws are reported once, in order.

Cost: each check re-runs the still detection over the whole buffer and each analysis re-runs the session
analysis (O(session) — fine for a bullpen session of minutes, the next step is analysing only the new
throw's window with the session context kept).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from throwlab.motion.anthropometry import Athlete
from throwlab.motion.errors import AnalysisError
from throwlab.motion.pipeline import AnalysisSettings, PriorAlignment, analyze_session
from throwlab.motion.recording import ArmRecording, ImuRecording
from throwlab.motion.results import ThrowResult
from throwlab.motion.segmentation import session_layout

from .protocol import ParsedBatch, SensorSamples

DEG = np.pi / 180.0


@dataclass
class _Buffer:
    """One sensor's samples so far (chunks, concatenated on demand)."""

    chunks: list[SensorSamples] = field(default_factory=list)
    n: int = 0

    def add(self, s: SensorSamples) -> None:
        if s.n_samples:
            self.chunks.append(s)
            self.n += s.n_samples

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        if len(self.chunks) > 1:  # compact, so the next call is cheap
            c = self.chunks
            mags = [x.mag_ut for x in c]
            mag = None if any(m is None for m in mags) else np.concatenate(mags)
            merged = SensorSamples(np.concatenate([x.line_no for x in c]), np.concatenate([x.seq for x in c]),
                                   np.concatenate([x.t_s for x in c]), np.concatenate([x.gyr_rps for x in c]),
                                   np.concatenate([x.acc_mps2 for x in c]), mag)
            self.chunks = [merged]
        s = self.chunks[0]
        return s.t_s, s.gyr_rps, s.acc_mps2, s.mag_ut


@dataclass(frozen=True)
class LiveSettings:
    """check_every_s: how often (data time) a throw's completion is checked once armed."""

    analysis: AnalysisSettings = field(default_factory=AnalysisSettings)
    check_every_s: float = 0.25


class LiveAnalyzer:
    """Feed batches; get each throw once, when it is complete. Not thread-safe (one per live session)."""

    def __init__(self, athlete: Athlete, settings: LiveSettings = LiveSettings(),
                 prior: PriorAlignment | None = None) -> None:
        self.athlete, self.settings, self.prior = athlete, settings, prior
        self._ua, self._fa = _Buffer(), _Buffer()
        self._armed = False
        self._next_check_s = -np.inf
        self._reported_until_s = -np.inf
        self.throws: list[ThrowResult] = []
        self.last_error: str | None = None

    def recording(self) -> ArmRecording | None:
        """The session so far: both sensors on the times they share (None until both have samples)."""
        if not (self._ua.n and self._fa.n):
            return None
        (tu, gu, au, mu), (tf, gf, af, mf) = self._ua.arrays(), self._fa.arrays()
        _, iu, jf = np.intersect1d(np.round(tu, 6), np.round(tf, 6), assume_unique=True, return_indices=True)
        pick = lambda t, g, a, m, i: ImuRecording(t[i], g[i], a[i], None if m is None else m[i])  # noqa: E731
        return ArmRecording(pick(tu, gu, au, mu, iu), pick(tf, gf, af, mf, jf))

    def feed(self, batch: ParsedBatch) -> list[ThrowResult]:
        """Add a batch; returns the throws completed by it (usually none)."""
        self._ua.add(batch.upper_arm)
        self._fa.add(batch.forearm)
        fa = batch.forearm
        if fa.n_samples and not self._armed:
            speed = np.linalg.norm(fa.gyr_rps, axis=1).max() / DEG
            self._armed = speed >= self.settings.analysis.segmentation.throw_min_peak_dps
        if not self._armed or not fa.n_samples or fa.t_s[-1] < self._next_check_s:
            return []
        self._next_check_s = float(fa.t_s[-1]) + self.settings.check_every_s
        return self._check()

    def _check(self) -> list[ThrowResult]:
        rec = self.recording()
        if rec is None or rec.upper_arm.n_samples < 100:
            return []
        seg = self.settings.analysis.segmentation
        try:
            layout = session_layout(rec, seg, alignment_optional=self.prior is not None)
        except AnalysisError as e:  # e.g. the alignment trial is not over yet
            self.last_error = str(e)
            return []
        fs = rec.upper_arm.fs_hz
        need = 2 * int(round(seg.window_margin_s * fs))
        t = rec.t_s
        complete = [k for k, (w, post) in enumerate(zip(layout.throws, layout.after))
                    if t[w.i0] > self._reported_until_s and post.n >= need]
        if not complete:
            return []
        try:
            result = analyze_session(rec, self.athlete, self.settings.analysis, prior=self.prior)
        except AnalysisError as e:
            self.last_error = str(e)
            return []
        new = [th for th in result.throws if th.start_s > self._reported_until_s
               and th.end_s <= t[-1] and th.index in complete]
        if new:
            self._reported_until_s = max(th.end_s for th in new)
            self._armed = False  # re-armed by the next fast motion
            self.throws.extend(new)
        return new
