"""Where each IMU sits on its segment, from the recording itself (issue 11.1).

Nobody measures a sensor's position to the centimetre, and the loads depend on it: a forearm sensor worn at the
wrist but analysed at the default 70 % of the forearm put the elbow-varus peak 55 % high; a sensor 4 cm off the
segment's axis declared on it, 12–15 %. The data know better. Both sensors sit on one chain, so they see the
same elbow acceleration (Seel, Schauer & Raisch 2012, "Joint axis and position estimation from inertial
measurement data by exploiting kinematic constraints", eq. 5, here with the sensors' relative attitude known
from the strapdown between two stills, as the mount check computes it)::

    f_um + K_um o_um = R_um←fm (f_fm + K_fm o_fm),     K = [α×] + [ω×]²

with f each sensor's specific force, ω its body rate (bias-corrected) and α = dω/dt, o the vector from the
sensor to the elbow in the sensor's own frame. α is a Savitzky–Golay derivative of degree 6 over about 13 ms
(at least 7 samples, :func:`rate_derivative`): a central difference attenuates a throw's 10–20 Hz content by
14 % at 100 Hz and biased o by up to 27 mm (6 mm at 250 Hz); this one, 5 mm and 1 mm. It is linear in (o_um, o_fm): least squares over one fast motion
(a throw: ω up to 50 rad/s, |K| up to 2500 s⁻²), :func:`elbow_from_sensors`. The elbow's two axes (flexion of
the humerus, pronation about the forearm's long axis) meet at the elbow centre, which is the one point fixed in
both segments: o is observable (for a 1-DOF hinge its component along the axis would not be).

Over the session (:func:`sensor_positions`): o is a constant of the sensor's mount, in the sensor's frame —
also after a strap turned about the segment's long axis, which passes through the elbow — so the throws'
estimates are pooled there: the median, those within ``outlier_factor`` robust standard deviations of it
kept, their mean; its standard error is the kept estimates' scatter over √n (at least the least-squares
error of a single one). The position in the segment frame (CONVENTIONS: from the proximal joint centre) follows
through the mount: upper arm ``[0, 0, −L] − R_seg_imu o_um`` (L its length: the shoulder is not seen, only the
elbow — the loads need the sensor's offset from the elbow, which does not depend on L), forearm
``−R_seg_imu o_fm``.

Which position is used (``SensorPositionSettings.use``): "auto" — the declared one where ``session.json``
gives it, else the estimate, else the default (no usable throw: all clipped or too slow, a recording without an
alignment trial); a declared position farther than ``max(tolerance_m, 3 × the estimate's error)`` from the
estimate gets a warning on the session and on every throw ("the declared position is used"). "estimated" —
the estimate wherever there is one; "declared" — never the estimate (it is still reported).

Accuracy on the simulator (tests/motion/test_sensor_position.py, 1 kHz, random skin mounts and a wrist-worn
forearm sensor): within 5 mm per component; load peaks with estimated positions within 5 % of the truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.signal import savgol_filter

from ._rows import skew

IMUS = ("upper_arm", "forearm")
Source = Literal["declared", "estimated", "default"]


@dataclass(frozen=True)
class SensorPositionSettings:
    """How each IMU's position on its segment is chosen (module docstring).

    use: "auto" (declared, else estimated, else default), "estimated" (the estimate wherever there is one),
    "declared" (declared, else default: the estimate only reported).
    tolerance_m: a declared position farther than max(tolerance_m, 3 × the estimate's standard error) from the
    estimate is warned about (3 cm: a tape measure on a sleeve; the loads move by ~3 % per cm of lever).
    max_se_m: an estimate is used only when its standard error (the largest component) is at most this.
    outlier_factor: per-throw estimates farther than this many robust standard deviations (1.4826 × MAD, per
    component, at least ``min_spread_m``) from the median are left out of the mean.
    """

    use: Literal["auto", "estimated", "declared"] = "auto"
    tolerance_m: float = 0.03
    max_se_m: float = 0.01
    outlier_factor: float = 4.0
    min_spread_m: float = 0.002


@dataclass(frozen=True)
class SensorPosition:
    """One IMU's position on its segment, as used and as estimated (right-arm data inside the core).

    position_m: (3,) the position used, segment frame, from the proximal joint centre, m; source: where it
    comes from. estimate_m, se_m: (3,) the estimate in the segment frame (with the trial's mount) and its
    standard error, m, or None when no throw gave one; elbow_imu_m: (3,) the sensor-to-elbow vector in the
    sensor's own frame (the pooled o), or None; n_throws: the throws pooled; declared_m: (3,) the declared
    position or None; difference_m: |declared − estimate| or None; disagrees: it is beyond the tolerance;
    from_clipped: the estimate comes from clipped throws only (less certain: ~2 cm on the simulator's
    professional throws at a ±2000 °/s gyroscope, against < 1 mm from clean ones).
    """

    position_m: np.ndarray
    source: Source
    estimate_m: np.ndarray | None
    se_m: np.ndarray | None
    elbow_imu_m: np.ndarray | None
    n_throws: int
    declared_m: np.ndarray | None
    difference_m: float | None
    disagrees: bool
    from_clipped: bool = False

    def in_segment(self, R_seg_imu: np.ndarray, length_m: float, imu: str) -> np.ndarray:
        """(3,) the position to analyse a throw with, for that throw's mount R_seg_imu (3, 3): the pooled o
        through it when the estimate is used (a re-aligned mount after a strap slip moves the sensor), else
        ``position_m``."""
        if self.source != "estimated" or self.elbow_imu_m is None:
            return self.position_m
        return _from_elbow(R_seg_imu, self.elbow_imu_m, length_m, imu)


def _from_elbow(R_seg_imu: np.ndarray, o_imu: np.ndarray, length_m: float, imu: str) -> np.ndarray:
    """(…, 3) sensor position in the segment frame from the sensor-to-elbow vector o (…, 3) in its frame."""
    elbow_seg = np.array([0.0, 0.0, -length_m]) if imu == "upper_arm" else np.zeros(3)
    return elbow_seg - np.einsum("...ij,...j->...i", R_seg_imu, o_imu)


def rate_derivative(t_s: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(n, …) d/dt of (n, …) samples x at times t_s (n,) s: a Savitzky–Golay derivative of degree 6 over
    max(7, ≈ 13 ms) samples on a uniform clock (flat to < 1 % up to 0.17 × the sample rate at 7 samples), a
    central difference (``np.gradient``) on a non-uniform one or a short motion."""
    n = t_s.shape[0]
    dt = np.diff(t_s)
    step = float(np.median(dt)) if dt.size else 0.0
    window = max(7, int(np.ceil(0.013 / step)) | 1) if step > 0 else 0
    if step <= 0 or n < window or float(np.max(np.abs(dt - step))) > 1e-3 * step:
        return np.gradient(x, t_s, axis=0)
    return savgol_filter(x, window, 6, deriv=1, delta=step, axis=0, mode="interp")


def elbow_from_sensors(t_s: np.ndarray, gyr_rps: np.ndarray, acc_mps2: np.ndarray, R12: np.ndarray,
                       keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The elbow's position in each sensor's frame over one motion: o (2, 3) m and its covariance (2, 3, 3) m²
    (NaN when the motion does not determine it).

    ``f_um + K_um o_um = R_um←fm (f_fm + K_fm o_fm)``, K = [α×] + [ω×]² of each sensor's body rates ω and their
    derivative α (:func:`rate_derivative`; module docstring): linear least squares in (o_um, o_fm) over the samples ``keep`` (n,) bool
    (the others clipped). The covariance is the residual's scatter times (LᵀL)⁻¹ (white-noise residuals: a
    lower bound). t_s (n,) s; gyr_rps (n, 2, 3) bias-corrected rad/s; acc_mps2 (n, 2, 3) specific force, m/s²;
    R12 (n, 3, 3) R_imu_um←imu_fm; index 0 the upper arm, 1 the forearm."""
    if np.count_nonzero(keep) < 8:
        return np.full((2, 3), np.nan), np.full((2, 3, 3), np.nan)
    alpha = rate_derivative(t_s, gyr_rps)[keep]
    R12, w, f = R12[keep], gyr_rps[keep], acc_mps2[keep]
    K = [skew(alpha[:, j]) + skew(w[:, j]) @ skew(w[:, j]) for j in range(2)]
    L = np.concatenate([K[0], -(R12 @ K[1])], axis=2).reshape(-1, 6)
    y = (np.einsum("nij,nj->ni", R12, f[:, 1]) - f[:, 0]).reshape(-1)
    N = L.T @ L
    if np.linalg.cond(N) > 1e12:
        return np.full((2, 3), np.nan), np.full((2, 3, 3), np.nan)
    o = np.linalg.solve(N, L.T @ y)
    sigma2 = float(np.sum((L @ o - y) ** 2)) / max(y.size - 6, 1)
    C = sigma2 * np.linalg.inv(N)
    return o.reshape(2, 3), np.stack([C[:3, :3], C[3:, 3:]])


def _pool(o: np.ndarray, cov: np.ndarray, settings: SensorPositionSettings
          ) -> tuple[np.ndarray, np.ndarray, int] | None:
    """Robust mean (3,), its standard error (3,) and the count of (G, 3) per-throw estimates (NaN rows: none);
    None when there are none."""
    ok = np.all(np.isfinite(o), axis=1)
    o, cov = o[ok], cov[ok]
    if o.shape[0] == 0:
        return None
    med = np.median(o, axis=0)
    spread = np.maximum(1.4826 * np.median(np.abs(o - med), axis=0), settings.min_spread_m)
    inlier = np.all(np.abs(o - med) <= settings.outlier_factor * spread, axis=1)
    o, cov = o[inlier], cov[inlier]
    n = o.shape[0]
    own = np.sqrt(np.median(np.diagonal(cov, axis1=1, axis2=2), axis=0))   # one throw's least-squares error
    scatter = o.std(axis=0, ddof=1) if n > 1 else np.zeros(3)
    return o.mean(axis=0), np.maximum(scatter, own) / np.sqrt(n), n


def sensor_positions(elbow_imu_m: np.ndarray, elbow_cov_m2: np.ndarray, R_seg_imu: dict[str, np.ndarray],
                     lengths_m: dict[str, float], declared_m: dict[str, np.ndarray | None],
                     default_m: dict[str, np.ndarray], settings: SensorPositionSettings = SensorPositionSettings(),
                     elbow_clipped_imu_m: np.ndarray | None = None, elbow_clipped_cov_m2: np.ndarray | None = None
                     ) -> dict[str, SensorPosition]:
    """Each IMU's position on its segment from the throws' elbow estimates (module docstring).

    elbow_imu_m: (G, 2, 3) per motion the sensor-to-elbow vector in each sensor's frame (NaN: not estimated;
    index 0 upper arm, 1 forearm), m; elbow_cov_m2: (G, 2, 3, 3) its covariance, m²; elbow_clipped_imu_m,
    elbow_clipped_cov_m2: the same from throws with clipped samples, estimated without them — used only when
    no clean throw gave an estimate (a professional's throws all clip a ±2000 °/s gyroscope); R_seg_imu: per IMU (3, 3),
    the trial's mount (the reported estimate is in this segment frame); lengths_m: per IMU the segment length,
    m; declared_m: per IMU (3,) the position session.json declares, or None; default_m: per IMU (3,) the
    population default. Returns per IMU a SensorPosition."""
    out = {}
    for j, imu in enumerate(IMUS):
        pooled = _pool(elbow_imu_m[:, j], elbow_cov_m2[:, j], settings) if elbow_imu_m.size else None
        from_clipped = pooled is None and elbow_clipped_imu_m is not None and elbow_clipped_imu_m.size > 0
        if from_clipped:
            pooled = _pool(elbow_clipped_imu_m[:, j], elbow_clipped_cov_m2[:, j], settings)
        declared = None if declared_m.get(imu) is None else np.asarray(declared_m[imu], dtype=float)
        est = se = o = None
        n = 0
        if pooled is not None and float(np.max(pooled[1])) <= settings.max_se_m:
            o, se_imu, n = pooled
            A = np.asarray(R_seg_imu[imu], dtype=float)
            est = _from_elbow(A, o, lengths_m[imu], imu)
            se = np.sqrt(np.diag(A @ np.diag(se_imu**2) @ A.T))
        diff = None if est is None or declared is None else float(np.linalg.norm(declared - est))
        disagrees = diff is not None and diff > max(settings.tolerance_m, 3.0 * float(np.linalg.norm(se)))
        if est is not None and (settings.use == "estimated" or (settings.use == "auto" and declared is None)):
            position, source = est, "estimated"
        elif declared is not None:
            position, source = declared, "declared"
        else:
            position, source = np.asarray(default_m[imu], dtype=float), "default"
        out[imu] = SensorPosition(position, source, est, se, o, n, declared, diff, disagrees,
                                  bool(from_clipped and est is not None))
    return out
