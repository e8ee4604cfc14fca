"""Online analysis of a live session: samples arrive in batches, each throw is analysed as soon as the still
period after it is long enough, by the same pipeline as an upload (``analyze_session``).

Pure (no I/O): the caller feeds :class:`~throwlab.live.protocol.ParsedBatch` objects (from a serial port or
a websocket) and stores or pushes the throws it gets back; raw bytes are the caller's to keep verbatim.

Two phases, so the work per throw does not grow with the session:

1. **Alignment.** Until the alignment trial is over, the protocol layout is computed on the recording so
   far (short: the trial comes first). When the still after the flexion repetitions is over (motion after
   it, or ``neutral_min_s`` of it seen), the trial is analysed once (``analyze_session`` on the recording up
   to there): the sensor-to-segment alignment, the magnetic reference, the still thresholds and each IMU's
   attitude in that still (propagated by the gyroscope from the neutral posture). With an earlier alignment
   of the day (``prior``) and no trial of its own, the prior is taken as soon as a fast motion is seen.
2. **Throws.** From then on only the *tail* — the recording since the still before the next throw — is
   looked at: the layout of the tail with the session's still thresholds and largest peak so far, and, when
   a throw's after-still is at least twice the analysis margin long, ``analyze_session`` of the tail with the
   session's alignment and the attitude at the tail's first still (``PriorAlignment.R_g_imu_start``), so the
   gyroscope-propagated heading is the same chain as in an upload. The attitude is then carried to the
   throw's after-still, which becomes the next tail's start.

The numbers agree with analysing the whole file afterwards within the small differences of still-window
edges (the thresholds adapt to the data seen so far; an upload's adapt to the whole session) — the stored
session is re-analysed from the raw stream when it ends. Throws are reported once, in order, numbered
through the session.

The live pose (:meth:`LiveAnalyzer.pose`, for a 3-D view at display rate) integrates the new gyro samples
from the tail's anchor attitude: cheap, and drift-free enough for display over a throw cycle.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from throwlab.formats.results_json import session_to_dict
from throwlab.motion.anthropometry import Athlete
from throwlab.motion.attitude import strapdown, triad
from throwlab.motion.calibration import ImuCalibration, apply_calibration
from throwlab.motion.errors import AnalysisError
from throwlab.motion.pipeline import (AnalysisSettings, PriorAlignment, analyze_session, gyro_attitudes_at_stills,
                                     still_mean)
from throwlab.motion.recording import ArmRecording
from throwlab.motion.results import ThrowResult
from throwlab.motion.segmentation import SessionLayout, session_layout

from .assemble import StreamAssembler
from .protocol import ParsedBatch, SensorSamples

DEG = np.pi / 180.0
UP = np.array([0.0, 0.0, 1.0])
IMUS = ("upper_arm", "forearm")

#: What :attr:`LiveAnalyzer.status` says, for people.
WAITING = "waiting for the alignment trial"
#: with a setup's alignment to fall back on: the first fast motion decides (a trial first is preferred)
WAITING_OR_SETUP = "waiting for the alignment trial or the first throw (the setup's alignment)"
READY = "ready: throws are analysed as they end"


@dataclass(frozen=True)
class LiveSettings:
    """check_every_s: how often (data time) the tail is looked at once a fast motion was seen, until the
    throw's after-still shows; from then on the check is made at the exact data time the after-still is long
    enough (so a throw is reported with the batch that completes it, not up to a check period later);
    max_tail_s: past this much data without a throw, the tail is moved up to its latest still window (keeps
    the work bounded while the athlete walks around); pose_moving_dps: forearm speed above which the pose is
    reported as moving."""

    analysis: AnalysisSettings = field(default_factory=AnalysisSettings)
    check_every_s: float = 0.05
    max_tail_s: float = 60.0
    pose_moving_dps: float = 30.0


@dataclass(frozen=True)
class LivePose:
    """The arm at the newest sample, physical (athlete's own) global frame, shoulder at the origin.

    t_s: session time; R_g_um, R_g_fm: (3, 3) segment attitudes; p_*_g: (3,) joint positions, m; moving:
    the forearm turns faster than ``LiveSettings.pose_moving_dps``."""

    t_s: float
    R_g_um: np.ndarray
    R_g_fm: np.ndarray
    p_shoulder_g: np.ndarray
    p_elbow_g: np.ndarray
    p_wrist_g: np.ndarray
    moving: bool


@dataclass(frozen=True)
class _Context:
    """What the throw phase keeps of the session: alignment (physical frames), still thresholds, the largest
    segment peak so far, and a session-level result of the alignment part (for the contract)."""

    R_seg_imu: dict[str, np.ndarray]
    mag_ref_g_ut: dict[str, np.ndarray | None]
    thresholds: tuple[float, float]
    alignment_doc: dict | None


def _calibrated(s: SensorSamples, cal: ImuCalibration) -> SensorSamples:
    if not s.n_samples:
        return s
    r = apply_calibration(s.to_recording(), cal)
    return replace(s, gyr_rps=r.gyr_rps, acc_mps2=r.acc_mps2, mag_ut=r.mag_ut)


class LiveAnalyzer:
    """Feed batches; get each throw once, when it is complete. Not thread-safe (one per live session)."""

    def __init__(self, athlete: Athlete, settings: LiveSettings = LiveSettings(),
                 prior: PriorAlignment | None = None,
                 calibration: Mapping[str, ImuCalibration] | None = None) -> None:
        """calibration: per IMU name its calibration (a bundle's ``calibration.json``: applied to every
        sample first, eq. 73, as the bundle reader does for the stored stream)."""
        self.athlete, self.settings, self.prior = athlete, settings, prior
        self.calibration = dict(calibration or {})
        self._asm = StreamAssembler()
        self._ctx: _Context | None = None
        self._tail0 = 0                                  # store index where the tail starts (a still window)
        self._R_start: dict[str, np.ndarray] | None = None   # attitude of each IMU in the tail's first still
        self._top = 0.0
        self._armed = False
        self._next_check_s = -np.inf
        self._n_reported = 0
        self._pose_state: tuple[int, dict[str, np.ndarray], dict[str, np.ndarray]] | None = None
        self.throws: list[ThrowResult] = []
        self.last_error: str | None = None

    # ------------------------------------------------------------------------------------------- status

    @property
    def status(self) -> str:
        if self._ctx is not None:
            return READY
        return WAITING if self.prior is None else WAITING_OR_SETUP

    @property
    def alignment(self) -> dict | None:
        """The output contract's ``alignment`` object (physical frames) once the alignment is known."""
        return None if self._ctx is None else self._ctx.alignment_doc

    @property
    def n_samples(self) -> int:
        """Paired samples received (both sensors at the same instant)."""
        return self._asm.n_samples

    @property
    def assembly(self):
        """Pairing statistics (:class:`~throwlab.live.assemble.AssemblyStats`)."""
        return self._asm.stats

    def recording(self) -> ArmRecording | None:
        """The session so far: both sensors on the times they share (None until both have samples)."""
        return self._asm.recording() if self._asm.n_samples else None

    # -------------------------------------------------------------------------------------------- input

    def feed(self, batch: ParsedBatch) -> list[ThrowResult]:
        """Add a batch; returns the throws completed by it (usually none)."""
        if self.calibration:
            batch = replace(batch, **{name: _calibrated(batch.sensor(name), self.calibration[name])
                                      for name in IMUS if name in self.calibration})
        added = self._asm.add(batch)
        if not added:
            return []
        t = self._asm.t_s()
        fa = self._asm.recording(self._asm.n_samples - added).forearm
        if not self._armed:
            self._armed = self._fast(fa.gyr_rps)
        now = float(t[-1])
        if now < self._next_check_s:
            return []
        if self._ctx is None:
            # the alignment phase re-reads the whole (short) recording: check less often as it grows
            self._next_check_s = now + max(self.settings.check_every_s, 0.01 * (now - float(t[0])))
            self._try_alignment()
            if self._ctx is None:
                return []
        else:
            self._next_check_s = now + self.settings.check_every_s
        if not self._armed:
            if now - float(t[self._tail0]) > self.settings.max_tail_s:
                self._move_tail()
            return []
        return self._check_throws()

    # ---------------------------------------------------------------------------------- alignment phase

    def _try_alignment(self) -> None:
        rec = self._asm.recording()
        if rec.upper_arm.n_samples < 100:
            return
        seg = self.settings.analysis.segmentation
        fs = rec.upper_arm.fs_hz
        try:
            layout = session_layout(rec, seg, alignment_optional=self.prior is not None)
        except AnalysisError as e:  # the trial is not over yet, or not there
            self.last_error = str(e)
            return
        trim = int(round(self.settings.analysis.still_trim_s * fs))
        if layout.neutral is not None:
            back = layout.neutral_after
            k = layout.stills.index(back)
            over = k + 1 < len(layout.stills) or back.i1 < rec.upper_arm.n_samples - 1 or \
                back.n >= seg.neutral_min_s * fs
            if not over:
                return
            part = self._asm.recording(0, back.i1)
            try:
                res = analyze_session(part, self.athlete, self.settings.analysis)
            except AnalysisError as e:
                self.last_error = str(e)
                return
            R_seg = {n: a.R_seg_imu for n, a in res.alignment.items()}
            mags = dict(res.magnetic_reference_g_ut)
            stills = layout.stills[layout.stills.index(layout.neutral):k + 1]
            # in the neutral posture R_g_seg = I: R_g_imu = R_seg_imu; then propagated to the still after the reps
            self._R_start = {n: gyro_attitudes_at_stills(imu, stills, R_seg[n], trim)[-1]
                             for n, imu in zip(IMUS, (part.upper_arm, part.forearm))}
            doc = session_to_dict(res)["alignment"]
            self._tail0 = back.i0
        elif self.prior is not None and self._armed:  # no trial of its own: the day's setup
            first = layout.stills[0]
            R_seg = {n: np.asarray(self.prior.R_seg_imu[n], dtype=float) for n in IMUS}
            mags = {n: (None if self.prior.magnetic_reference_g_ut.get(n) is None
                        else np.asarray(self.prior.magnetic_reference_g_ut[n], dtype=float)) for n in IMUS}
            if rec.upper_arm.mag_ut is None or any(m is None for m in mags.values()):
                self.last_error = ("this session has no alignment trial of its own, and reusing an earlier one "
                                   "needs the magnetometer: record the alignment trial at the start")
                return
            self._R_start = {}
            for n, imu in zip(IMUS, (rec.upper_arm, rec.forearm)):
                up = still_mean(imu.acc_mps2, first, trim)
                self._R_start[n] = triad(up, still_mean(imu.mag_ut, first, trim), UP, mags[n])
            doc = {n: {"R_seg_imu": R_seg[n].tolist(), "magnetic_reference_g_ut": mags[n].tolist(),
                       "source": "reused"} for n in IMUS}
            self._tail0 = first.i0
        else:
            return
        self._ctx = _Context(R_seg, mags, (layout.gyro_threshold_dps, layout.acc_threshold_g), doc)
        self._top = 0.0
        self._pose_state = None
        self.last_error = None

    # ------------------------------------------------------------------------------------- throw phase

    def _tail_layout(self) -> tuple[ArmRecording, SessionLayout] | None:
        rec = self._asm.recording(self._tail0)
        if rec.upper_arm.n_samples < 100:
            return None
        try:
            layout = session_layout(rec, self.settings.analysis.segmentation, find_alignment=False,
                                    thresholds=self._ctx.thresholds, top_peak_dps=self._top)
        except AnalysisError as e:
            self.last_error = str(e)
            return None
        return rec, layout

    def _check_throws(self) -> list[ThrowResult]:
        got = self._tail_layout()
        if got is None:
            return []
        rec, layout = got
        fs = rec.upper_arm.fs_hz
        need = 2 * int(round(self.settings.analysis.segmentation.window_margin_s * fs))
        done = [k for k, post in enumerate(layout.after) if post.n >= need]
        if not done:
            if layout.throws:  # its after-still has begun: check again exactly when it is long enough
                post = layout.after[0]
                self._next_check_s = float(rec.t_s[post.i0]) + (need - 0.5) / fs
            if rec.t_s[-1] - rec.t_s[0] > self.settings.max_tail_s:
                self._move_tail(rec, layout)
            return []
        n = done[-1] + 1  # throws complete in order: the first n
        part = replace(layout, throws=layout.throws[:n], before=layout.before[:n], after=layout.after[:n],
                       peaks_dps=layout.peaks_dps[:n])
        prior = PriorAlignment(self._ctx.R_seg_imu, self._ctx.mag_ref_g_ut, self._R_start)
        try:
            result = analyze_session(rec, self.athlete, self.settings.analysis, prior=prior, layout=part)
        except AnalysisError as e:
            self.last_error = str(e)
            return []
        new = [replace(th, index=self._n_reported + k) for k, th in enumerate(result.throws)]
        self._n_reported += len(new)
        self.throws.extend(new)
        self._top = max(self._top, layout.top_peak_dps)
        self._advance_to(rec, layout, layout.stills.index(layout.after[n - 1]))
        # re-armed by the next fast motion — which a large batch may already hold (the next throw's start)
        self._armed = self._fast(self._asm.recording(self._tail0).forearm.gyr_rps)
        self.last_error = None
        return new

    def _fast(self, gyr_rps: np.ndarray) -> bool:
        """Whether forearm rates (N, 3) rad/s reach a throw's minimum peak speed."""
        if not len(gyr_rps):
            return False
        speed = float(np.linalg.norm(gyr_rps, axis=1).max()) / DEG
        return speed >= self.settings.analysis.segmentation.throw_min_peak_dps

    def _advance_to(self, rec: ArmRecording, layout: SessionLayout, k: int) -> None:
        """Move the tail's start to still window ``k`` of the tail, carrying the attitude there."""
        if k <= 0:
            return
        trim = int(round(self.settings.analysis.still_trim_s * rec.upper_arm.fs_hz))
        stills = layout.stills[:k + 1]
        self._R_start = {n: gyro_attitudes_at_stills(imu, stills, self._R_start[n], trim)[-1]
                         for n, imu in zip(IMUS, (rec.upper_arm, rec.forearm))}
        self._tail0 += stills[-1].i0
        self._pose_state = None

    def _move_tail(self, rec: ArmRecording | None = None, layout: SessionLayout | None = None) -> None:
        """No throw for a long time: start the tail at its latest still window (the set position of any
        throw still to come) — or at the set position of a throw whose after-still is still too short — so the
        work stays bounded."""
        if layout is None:
            got = self._tail_layout()
            if got is None:
                return
            rec, layout = got
        self._top = max(self._top, layout.top_peak_dps)
        k = layout.stills.index(layout.before[0]) if layout.throws else len(layout.stills) - 1
        self._advance_to(rec, layout, k)

    # --------------------------------------------------------------------------------------------- pose

    def pose(self) -> LivePose | None:
        """The arm at the newest sample (None until the alignment is known)."""
        if self._ctx is None or self._R_start is None:
            return None
        n = self._asm.n_samples
        if self._pose_state is None:  # anchor: the tail's first still, bias from its mean
            rec = self._asm.recording(self._tail0)
            w = max(2, min(rec.upper_arm.n_samples, int(round(0.2 * rec.upper_arm.fs_hz))))
            bias = {name: imu.gyr_rps[:w].mean(axis=0) for name, imu in zip(IMUS, (rec.upper_arm, rec.forearm))}
            self._pose_state = (self._tail0, dict(self._R_start), bias)
        i, R, bias = self._pose_state
        if n - 1 > i:
            rec = self._asm.recording(i, n)
            R = {name: strapdown(imu.t_s, imu.gyr_rps - bias[name], R[name])[-1]
                 for name, imu in zip(IMUS, (rec.upper_arm, rec.forearm))}
            self._pose_state = (n - 1, R, bias)
        last = self._asm.recording(n - 1, n)
        R_g_um = R["upper_arm"] @ self._ctx.R_seg_imu["upper_arm"].T
        R_g_fm = R["forearm"] @ self._ctx.R_seg_imu["forearm"].T
        elbow = R_g_um @ np.array([0.0, 0.0, -self.athlete.upper_arm.length_m])
        wrist = elbow + R_g_fm @ np.array([0.0, 0.0, -self.athlete.forearm.length_m])
        speed = float(np.linalg.norm(last.forearm.gyr_rps[0] - bias["forearm"])) / DEG
        return LivePose(float(last.t_s[0]), R_g_um, R_g_fm, np.zeros(3), elbow, wrist,
                        speed > self.settings.pose_moving_dps)
