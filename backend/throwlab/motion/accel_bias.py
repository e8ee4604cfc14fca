"""Accelerometer bias in the field, from the session's own stills (issue 11.3; Fong, Ong & Nee 2008).

A still sensor reads gravity alone, so its mean specific force has the length of gravity: ``|a_k − b| = g``
at every still k, whatever the sensor's orientation there (Fong et al. 2008, "Methods for in-field user
calibration of an inertial measurement unit without external equipment", the accelerometer's part, here with
the bias only: the scale factors belong to the calibration, calibration.py). A session holds many stills at
different orientations of each sensor — the alignment posture (arm hanging), every set position (upper arm
raised, elbow bent), every rest — so the bias is measurable in the directions their gravity vectors spread.

Why it matters: the alignment takes the segment's Z axis from the accelerometer in the neutral posture; a
15 mg bias tilts it by up to 0.9°, which leaks a few °/s of the arm's other rotations into pronation and
moves a shallow zero crossing — the start of pronation — by up to 28 ms (simulator, 1 kHz); the trajectory's
gravity removal gets the same error.

The fit (:func:`estimate_accel_bias`): Gauss–Newton on (b, g) of the residuals ``|a_k − b| − g``, each still
weighted 1 from ``full_weight_s`` of duration on, less for shorter ones (a still's mean is limited by the
arm's sway, not by the sensor's noise: one long rest must not outweigh the set positions), with
Gaussian priors — b about 0 with ``prior_sd_mps2`` per axis (a datasheet's initial offset), g about standard
gravity with ``g_prior_sd_mps2`` (local gravity varies ±0.27 %) — and ``still_sd_mps2`` as the accuracy of a
still's mean (an arm held still sways). The prior makes a direction the stills do not spread in keep its
bias near 0 (not corrected, not harmed) instead of an arbitrary value. Applied when the fit is consistent: the
residuals' RMS at most ``max_rms_mps2`` (a scale error of the accelerometer, or stills that are not still,
break |a − b| = g: then nothing is corrected and the session says so).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .recording import STANDARD_GRAVITY_MPS2

MG = STANDARD_GRAVITY_MPS2 / 1000.0   # one milli-g, m/s²


@dataclass(frozen=True)
class AccelBiasSettings:
    """The field estimate of each accelerometer's bias (module docstring).

    enabled: estimate and correct (off: the accelerometer as calibrated or as read).
    prior_sd_mps2: the bias expected per axis before the data (20 mg: a consumer MEMS part's initial offset).
    g_prior_sd_mps2: local gravity's spread about standard gravity (0.026 m/s²: ±0.27 %, equator to pole).
    still_sd_mps2: the accuracy of one still's mean specific force (2 mg: a held arm's sway, not the noise).
    full_weight_s: a still this long or longer counts fully (weight 1), a shorter one by its share of it.
    max_rms_mps2: the fit is applied only when the stills' RMS residual is at most this (4 mg).
    min_stills: fewer stills than this: nothing is estimated.
    iterations: Gauss–Newton passes.
    """

    enabled: bool = True
    prior_sd_mps2: float = 20 * MG
    g_prior_sd_mps2: float = 0.026
    still_sd_mps2: float = 2 * MG
    full_weight_s: float = 1.0
    max_rms_mps2: float = 4 * MG
    min_stills: int = 3
    iterations: int = 6


@dataclass(frozen=True)
class AccelBias:
    """One accelerometer's field bias estimate.

    bias_mps2: (3,) the estimate, sensor frame, m/s² (subtract it from the readings); se_mps2: (3,) its
    standard error (≈ prior_sd_mps2 in a direction the stills do not spread in); g_mps2: the gravity fitted;
    rms_residual_mps2: the stills' RMS of |a − b| − g after the fit; n_stills: stills used; applied: it is
    consistent and was subtracted (False: ``reason`` says why).
    """

    bias_mps2: np.ndarray
    se_mps2: np.ndarray
    g_mps2: float
    rms_residual_mps2: float
    n_stills: int
    applied: bool
    reason: str = ""


def estimate_accel_bias(acc_means_mps2: np.ndarray, durations_s: np.ndarray,
                        settings: AccelBiasSettings = AccelBiasSettings()) -> AccelBias:
    """The bias of one accelerometer from its mean specific force in W stills (module docstring).

    acc_means_mps2: (W, 3) each still's mean reading, sensor frame, m/s²; durations_s: (W,) how long each
    still lasted (its weight), s. Returns an AccelBias (``applied`` False with a reason when there are too few
    stills or the fit is inconsistent)."""
    a = np.asarray(acc_means_mps2, dtype=float).reshape(-1, 3)
    W = a.shape[0]
    if W < settings.min_stills or not settings.enabled:
        why = "switched off" if not settings.enabled else f"only {W} still period(s)"
        return AccelBias(np.zeros(3), np.full(3, settings.prior_sd_mps2), STANDARD_GRAVITY_MPS2, float("nan"), W,
                         False, why)
    w = np.minimum(np.asarray(durations_s, dtype=float).reshape(W) / settings.full_weight_s, 1.0)
    x = np.r_[np.zeros(3), STANDARD_GRAVITY_MPS2]     # (b, g)
    prior_mean = x.copy()
    P = np.diag(np.r_[np.full(3, settings.prior_sd_mps2 ** -2), settings.g_prior_sd_mps2 ** -2])
    s2 = settings.still_sd_mps2 ** 2
    for _ in range(settings.iterations):
        d = a - x[:3]
        n = np.linalg.norm(d, axis=1)
        r = n - x[3]
        J = np.concatenate([-d / n[:, None], -np.ones((W, 1))], axis=1)   # ∂r/∂(b, g)
        H = J.T @ (w[:, None] * J) / s2 + P
        step = np.linalg.solve(H, -(J.T @ (w * r)) / s2 - P @ (x - prior_mean))
        x = x + step
        if np.max(np.abs(step)) < 1e-7:
            break
    d = a - x[:3]
    r = np.linalg.norm(d, axis=1) - x[3]
    J = np.concatenate([-d / np.linalg.norm(d, axis=1)[:, None], -np.ones((W, 1))], axis=1)
    C = np.linalg.inv(J.T @ (w[:, None] * J) / s2 + P)
    rms = float(np.sqrt(np.sum(w * r**2) / np.sum(w)))
    applied = rms <= settings.max_rms_mps2
    reason = "" if applied else (f"the still periods do not agree on gravity's length ({rms / MG:.1f} mg RMS "
                                 f"after the fit, at most {settings.max_rms_mps2 / MG:.0f}): a scale error or "
                                 "stills that are not still; calibrate the accelerometer")
    return AccelBias(x[:3].copy(), np.sqrt(np.diag(C)[:3]), float(x[3]), rms, W, applied, reason)
