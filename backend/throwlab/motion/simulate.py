"""The project's own simulator: a protocol-following session with exact truth.

A rigid two-segment arm on a moving, turning trunk performs the recording protocol (neutral stand, five
shoulder flexion/extension repetitions, stand), then ``n_throws`` throws, each from a still set position to
a still rest. Every degree of freedom is a sum of minimum-jerk moves, so angles, rates and accelerations are
analytic; segment attitudes, angular velocities and accelerations follow exactly from
:mod:`throwlab.motion.kinematic_chain`, point accelerations from rigid-body kinematics. Two IMUs mounted at
arbitrary attitudes and positions see this through a sensor model with bias, bias drift (random walk),
white noise, quantisation, range clipping and a uniform magnetic field. The faults of real wearables can be
switched on: dropped samples (at the same instants in both files, or independently per sensor), a magnetic
disturbance (slow or sudden; carried by the sensor or in the world), strap slip (the sensor turning on its
segment mid-session) and pro-intensity throws that clip a ±2000 °/s gyroscope.

Joint angles (degrees; right arm; trunk frame = global when facing the target):
``R_g_um = Rz(psi) Rx(flex) Rz(h) Ry(-abd) Rz(axial)``, ``R_um_fm = Rx(elbow_flex) Rz(pron)`` — trunk yaw,
sagittal flexion (alignment trial only), horizontal adduction, abduction, humeral axial rotation (internal +),
elbow flexion, forearm pronation. A left-handed session is the exact mirror image (x → -x) of a right-handed one.

The truth is returned in the output contract's schema (``docs/output_contract.md``), so tests compare like with
like: rotation rates by their definitions on exact kinematics, chain timing from a 20 kHz evaluation, paths of
shoulder, elbow and wrist with the origin at the shoulder at the window start.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from .chain_timing import positive_lobe
from .dynamics import ArmMotion, Ball, default_ball_position, joint_loads, kinetics_dict
from .anthropometry import FOREARM_DEFAULTS, UPPER_ARM_DEFAULTS, Athlete, segment_params
from .kinematic_chain import chain_state
from .recording import ArmRecording, ImuRecording

DEG = np.pi / 180.0
MIRROR = np.diag([-1.0, 1.0, 1.0])
#: The simulated world's gravity (deliberately not the standard value the readers use for "g").
GRAVITY_MPS2 = 9.8062
SHOULDER_IN_TRUNK_M = np.array([0.18, 0.0, 1.45])
DOFS = ("psi", "flex", "h", "abd", "axial", "elbow", "pron", "trunk_x", "trunk_y")
ROTATION_NAMES = ("upper_arm_in_ex", "elbow_fx_es", "forearm_pn_sn")
TIMING_NAMES = {"upper_arm_in_ex": "upper_arm_internal_rotation", "elbow_fx_es": "elbow_extension",
                "forearm_pn_sn": "forearm_pronation"}


# ----------------------------------------------------------------------------------------------- motion script
def min_jerk(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk blend s(u) = 10u³ − 15u⁴ + 6u⁵ on u ∈ [0, 1] and its first two derivatives in u."""
    return (u**3 * (10 - 15 * u + 6 * u**2), 30 * u**2 * (1 - u) ** 2, 60 * u * (1 - u) * (1 - 2 * u))


@dataclass
class MotionScript:
    """Per-DOF lists of minimum-jerk moves ``(t0_s, duration_s, delta)`` and the running target."""

    start: dict[str, float]
    moves: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    target: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.target = dict(self.start)
        self.moves = {k: [] for k in self.start}

    def to(self, dof: str, t0: float, dur: float, value: float) -> None:
        """Move ``dof`` from its current target to ``value`` over ``[t0, t0 + dur]``."""
        self.moves[dof].append((t0, dur, value - self.target[dof]))
        self.target[dof] = value

    def evaluate(self, dof: str, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N,) value, rate and acceleration of one DOF at sorted times ``t_s``."""
        n = t_s.shape[0]
        y = np.full(n, self.start[dof], dtype=float)
        yd = np.zeros(n)
        ydd = np.zeros(n)
        steps = np.zeros(n + 1)
        for t0, dur, delta in self.moves[dof]:
            i0, i1 = np.searchsorted(t_s, [t0, t0 + dur])
            s, ds, dds = min_jerk((t_s[i0:i1] - t0) / dur)
            y[i0:i1] += delta * s
            yd[i0:i1] += delta * ds / dur
            ydd[i0:i1] += delta * dds / dur**2
            steps[i1] += delta
        y += np.cumsum(steps)[:n]
        return y, yd, ydd


NEUTRAL = dict(psi=0.0, flex=0.0, h=0.0, abd=0.0, axial=0.0, elbow=0.0, pron=0.0, trunk_x=0.0, trunk_y=0.0)
SET = dict(psi=-90.0, h=30.0, abd=20.0, axial=40.0, elbow=95.0, pron=-10.0)
REST = dict(psi=-90.0, h=0.0, abd=10.0, axial=0.0, elbow=12.0, pron=0.0)


@dataclass(frozen=True)
class ThrowPlan:
    """Timing of one scripted throw (session seconds)."""

    start_s: float   # first move leaves the set position
    end_s: float     # last move reaches the rest posture
    speed: float     # intensity factor of the fast moves


def _throw_moves(s: MotionScript, t0: float, k: float, rng: np.random.Generator) -> float:
    """Script one throw starting at ``t0`` with intensity ``k`` (≈0.8–1.05); returns its end time."""
    j = lambda sd=0.01: float(rng.normal(0.0, sd))  # noqa: E731  small timing jitter, s
    a = lambda v, sd=3.0: v + float(rng.normal(0.0, sd))  # noqa: E731  small amplitude jitter, deg
    # wind-up, stride and arm cocking
    s.to("psi", t0 + 0.30 + j(), 0.50, a(-72))
    s.to("trunk_y", t0 + 0.15 + j(), 0.95, a(0.7, 0.05))
    s.to("abd", t0 + 0.25 + j(), 0.80, a(95))
    s.to("h", t0 + 0.20 + j(), 0.70, a(-35))
    s.to("axial", t0 + 0.30 + j(), 0.70, a(-70))
    s.to("elbow", t0 + 0.30 + j(), 0.60, a(100))
    s.to("pron", t0 + 0.30 + j(), 0.70, a(-20))
    # late cocking: trunk rotation, external rotation, elbow flexion and supination
    s.to("psi", t0 + 0.92 + j(0.005), 0.36 / k, a(12))
    s.to("h", t0 + 0.95 + j(0.005), 0.34, a(5))
    s.to("axial", t0 + 1.00, 0.26, a(-170, 4))
    s.to("elbow", t0 + 1.00, 0.22, a(112))
    s.to("pron", t0 + 1.00, 0.28, a(-40))
    # acceleration: elbow extension, then internal rotation, then pronation (each lobe overlaps the
    # opposite rotation before it, so its zero crossings are transversal as in a real throw)
    s.to("elbow", t0 + 1.20, 0.065 / k, a(25))
    s.to("axial", t0 + 1.235, 0.075 / k, s.target["axial"] + a(130, 4))
    s.to("pron", t0 + 1.26, 0.09 / k, a(55))
    # deceleration and follow-through
    s.to("elbow", t0 + 1.235, 0.25, a(40))
    s.to("axial", t0 + 1.29, 0.20, s.target["axial"] - 10.0)
    s.to("pron", t0 + 1.33, 0.40, a(35))
    s.to("abd", t0 + 1.36, 0.35, a(60))
    s.to("h", t0 + 1.30, 0.40, a(45))
    # recovery to the rest posture
    end = t0 + 1.85 + 1.0
    for dof, value in REST.items():
        s.to(dof, t0 + 1.85, 1.0, value)
    s.to("trunk_y", t0 + 2.0, 0.85, 0.0)
    return end


def build_script(n_throws: int, rng: np.random.Generator, intensity: float = 1.0, first_rep_backward: bool = False
                 ) -> tuple[MotionScript, list[ThrowPlan], float, dict]:
    """The protocol: neutral stand, 5 flexion/extension reps, stand; then throws. Returns script, plans,
    session duration and the protocol's landmarks (session seconds). ``intensity`` scales the speed of the
    fast moves (1: a healthy bullpen throw, internal rotation ~2700–3300 °/s; 1.4: a professional's ~4500)."""
    s = MotionScript(dict(NEUTRAL))
    t = 4.0 + float(rng.uniform(0, 0.5))
    marks = {"neutral_still": (0.0, t)}
    if first_rep_backward:  # an athlete who swings the straight arm back first (shoulder extension, ~45°)
        s.to("flex", t, 1.0, -45.0)
        s.to("flex", t + 1.0, 1.0, 0.0)
        t += 2.0
    for _ in range(5):  # arm raised forward, elbow straight, sagittal plane
        s.to("flex", t, 1.0, 90.0 + float(rng.normal(0, 3)))
        s.to("flex", t + 1.0, 1.0, 0.0)
        t += 2.0
    marks["alignment_reps"] = (marks["neutral_still"][1], t)
    t += 3.0
    plans = []
    for _ in range(n_throws):
        for dof, value in SET.items():       # move to the set position
            s.to(dof, t, 1.5, value)
        t += 1.5 + float(rng.uniform(1.5, 2.5))  # hold the set position still
        k = float(rng.uniform(0.85, 1.0)) * intensity
        end = _throw_moves(s, t, k, rng)
        plans.append(ThrowPlan(t, end, k))
        t = end + float(rng.uniform(2.5, 3.0))  # still at rest after the throw
    return s, plans, t + 1.0, marks


# ---------------------------------------------------------------------------------------------- kinematics
@dataclass(frozen=True)
class ArmKinematics:
    """Exact kinematics at times ``t_s`` (N,), global frame, SI units. R_g_*: (N,3,3); vectors (N,3)."""

    t_s: np.ndarray
    R_g_um: np.ndarray
    R_g_fm: np.ndarray
    omega_um_g: np.ndarray
    omega_fm_g: np.ndarray
    alpha_um_g: np.ndarray
    alpha_fm_g: np.ndarray
    p_shoulder_g: np.ndarray
    a_shoulder_g: np.ndarray


def arm_kinematics(script: MotionScript, t_s: np.ndarray, athlete: Athlete) -> ArmKinematics:
    """Right-arm kinematics of ``script`` at ``t_s`` (mirror afterwards for a left-handed thrower)."""
    ev = {d: script.evaluate(d, t_s) for d in DOFS}
    sign = {"abd": -1.0}
    names = ("psi", "flex", "h", "abd", "axial", "elbow", "pron")
    q = np.stack([sign.get(d, 1.0) * ev[d][0] * DEG for d in names], axis=1)
    qd = np.stack([sign.get(d, 1.0) * ev[d][1] * DEG for d in names], axis=1)
    qdd = np.stack([sign.get(d, 1.0) * ev[d][2] * DEG for d in names], axis=1)
    um = chain_state("zxzyz", q[:, :5], qd[:, :5], qdd[:, :5])
    fm = chain_state("zxzyzxz", q, qd, qdd)
    # shoulder on the turning, translating trunk
    psi, psid, psidd = q[:, 0], qd[:, 0], qdd[:, 0]
    c, s = np.cos(psi), np.sin(psi)
    sx, sy, sz = SHOULDER_IN_TRUNK_M
    r = np.stack([c * sx - s * sy, s * sx + c * sy, np.full_like(c, sz)], axis=1)
    w = np.stack([np.zeros_like(psi), np.zeros_like(psi), psid], axis=1)
    wd = np.stack([np.zeros_like(psi), np.zeros_like(psi), psidd], axis=1)
    p_trunk = np.stack([ev["trunk_x"][0], ev["trunk_y"][0], np.zeros_like(psi)], axis=1)
    a_trunk = np.stack([ev["trunk_x"][2], ev["trunk_y"][2], np.zeros_like(psi)], axis=1)
    p_sh = p_trunk + r
    a_sh = a_trunk + np.cross(wd, r) + np.cross(w, np.cross(w, r))
    del athlete
    return ArmKinematics(t_s, um.R, fm.R, um.omega_rps, fm.omega_rps, um.alpha_rps2, fm.alpha_rps2, p_sh, a_sh)


def mirror_kinematics(k: ArmKinematics) -> ArmKinematics:
    """The mirror image across the sagittal plane x = 0: a left arm doing what the right arm did."""
    m = lambda v: v * np.array([-1.0, 1.0, 1.0])  # noqa: E731  polar vectors
    mR = lambda R: MIRROR @ R @ MIRROR  # noqa: E731
    return ArmKinematics(k.t_s, mR(k.R_g_um), mR(k.R_g_fm), -m(k.omega_um_g), -m(k.omega_fm_g),
                         -m(k.alpha_um_g), -m(k.alpha_fm_g), m(k.p_shoulder_g), m(k.a_shoulder_g))


def point_kinematics(R_g_seg: np.ndarray, omega_g: np.ndarray, alpha_g: np.ndarray, p_origin_g: np.ndarray,
                     a_origin_g: np.ndarray, r_seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and acceleration (N,3) of a point fixed at ``r_seg`` (3,) in a rigid segment."""
    r_g = R_g_seg @ r_seg
    return p_origin_g + r_g, a_origin_g + np.cross(alpha_g, r_g) + np.cross(omega_g, np.cross(omega_g, r_g))


@dataclass(frozen=True)
class JointPaths:
    """Shoulder, elbow, wrist and IMU positions and accelerations (N,3), global frame."""

    p_shoulder_g: np.ndarray
    p_elbow_g: np.ndarray
    p_wrist_g: np.ndarray
    p_imu_um_g: np.ndarray
    a_imu_um_g: np.ndarray
    p_imu_fm_g: np.ndarray
    a_imu_fm_g: np.ndarray


def joint_paths(k: ArmKinematics, athlete: Athlete) -> JointPaths:
    """Rigid-chain positions of the joints and IMUs for (possibly mirrored) kinematics ``k``."""
    ua, fa = athlete.upper_arm, athlete.forearm
    p_eb, a_eb = point_kinematics(k.R_g_um, k.omega_um_g, k.alpha_um_g, k.p_shoulder_g, k.a_shoulder_g,
                                  ua.r_distal_seg)
    p_wr, _ = point_kinematics(k.R_g_fm, k.omega_fm_g, k.alpha_fm_g, p_eb, a_eb, fa.r_distal_seg)
    p_ium, a_ium = point_kinematics(k.R_g_um, k.omega_um_g, k.alpha_um_g, k.p_shoulder_g, k.a_shoulder_g,
                                    ua.sensor_position_m)
    p_ifm, a_ifm = point_kinematics(k.R_g_fm, k.omega_fm_g, k.alpha_fm_g, p_eb, a_eb, fa.sensor_position_m)
    return JointPaths(k.p_shoulder_g, p_eb, p_wr, p_ium, a_ium, p_ifm, a_ifm)


def anatomical_rates_truth(k: ArmKinematics, handedness: str) -> dict[str, np.ndarray]:
    """Exact rotation rates (deg/s) by their definitions (output contract), positive = IR, extension,
    pronation, whatever the side: ``ω_um·Z_um``; d/dt of the included elbow angle; ``(ω_fm−ω_um)·Z_fm``."""
    side = -1.0 if handedness == "left" else 1.0  # a left arm's internal rotation is about −Z
    z_um, z_fm = k.R_g_um[:, :, 2], k.R_g_fm[:, :, 2]
    e_um, e_fm = z_um, -z_fm
    n = np.cross(e_um, e_fm)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    w_rel = k.omega_fm_g - k.omega_um_g
    return {
        "upper_arm_in_ex": side * np.einsum("ij,ij->i", k.omega_um_g, z_um) / DEG,
        "elbow_fx_es": np.einsum("ij,ij->i", w_rel, n) / DEG,
        "forearm_pn_sn": side * np.einsum("ij,ij->i", w_rel, z_fm) / DEG,
    }


# ---------------------------------------------------------------------------------------------- sensor model
@dataclass(frozen=True)
class SensorSpec:
    """One 3-axis sensor's error model (units of the sensor: deg/s, g or µT)."""

    range: float
    noise_density: float          # per √Hz
    bias_sd: float                # initial bias, per axis
    bias_walk: float = 0.0        # random-walk rate, per √s
    lsb: float | None = None      # quantisation step; None = 16-bit over ±range


@dataclass(frozen=True)
class SimulationSettings:
    """What to simulate. Defaults: a 2-throw, 1 kHz session of a healthy bullpen throw on a modern
    high-range IMU (±4000 °/s, ±100 g) with a magnetometer."""

    fs_hz: float = 1000.0
    n_throws: int = 2
    seed: int = 0
    handedness: str = "right"
    with_mag: bool = True
    gyro: SensorSpec = SensorSpec(range=4000.0, noise_density=0.005, bias_sd=0.5, bias_walk=0.002)
    acc: SensorSpec = SensorSpec(range=100.0, noise_density=150e-6, bias_sd=0.002)
    mag: SensorSpec = SensorSpec(range=4900.0, noise_density=0.01, bias_sd=0.0, lsb=0.15)
    mag_field_ut: float = 48.0
    mag_inclination_deg: float = 60.0
    ball_mass_kg: float = 0.0             # a ball at the hand until release (truth kinetics include it)
    drop_bursts: int = 0                  # bursts of 1–5 dropped samples at random times (both files)
    drop_in_acceleration: bool = False    # also drop 3 samples in each throw's acceleration phase
    independent_drops: bool = False       # each sensor loses its own samples (two radios): files differ in rows
    intensity: float = 1.0                # speed of the fast moves (see build_script); 1.4 ≈ a professional
    first_rep_backward: bool = False      # the alignment trial starts with a backward swing of the arm
    sensor_placement: str = "skin"        # "skin": fixed skin points; "wrist": forearm IMU at the wrist (the
                                          # seed's); "random": anywhere around and along each segment
    mag_disturbance: "MagneticDisturbance | None" = None
    strap_slip: "StrapSlip | None" = None


@dataclass(frozen=True)
class MagneticDisturbance:
    """A change of the magnetic field one sensor sees, growing from 0 at ``onset_s`` to ``fraction`` × the
    field strength over ``rise_s`` (0: a step) and staying. ``carried``: a hard-iron offset that moves with
    the sensor (a phone in the sleeve; fixed in the sensor frame) — otherwise fixed in the world (a steel
    fence near the mound). ``direction``: unit vector of the offset in that frame; None = horizontal,
    perpendicular to the field (turns the heading most)."""

    imu: str = "forearm"
    onset_s: float = 25.0
    rise_s: float = 30.0
    fraction: float = 0.3
    carried: bool = False
    direction: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class StrapSlip:
    """The sensor of ``imu`` turns on its segment by ``angle_deg`` about the segment axis ``axis_seg`` (unit;
    default the long axis: a sleeve twisting), smoothly over ``duration_s`` from ``time_s``; None = in the
    still after the first throw. Its position is kept (a pivot, not a slide: a few millimetres at most)."""

    imu: str = "forearm"
    angle_deg: float = 8.0
    axis_seg: tuple[float, float, float] = (0.0, 0.0, 1.0)
    time_s: float | None = None
    duration_s: float = 0.3


@dataclass(frozen=True)
class SimulatedSession:
    """A simulated recording with its exact truth in the output contract's schema (``truth``)."""

    recording: ArmRecording
    athlete: Athlete
    truth: dict
    plans: tuple[ThrowPlan, ...]
    #: what each sensor's own file holds: the recording's samples, except with ``independent_drops``, where
    #: each file lacks its own sensor's lost samples (``recording`` keeps the instants both have)
    files: dict[str, ImuRecording] | None = None


def _sensor(clean: np.ndarray, spec: SensorSpec, fs_hz: float, rng: np.random.Generator) -> np.ndarray:
    n = clean.shape[0]
    bias = rng.normal(0.0, spec.bias_sd, 3) + np.cumsum(
        rng.normal(0.0, spec.bias_walk / np.sqrt(fs_hz), (n, 3)), axis=0)
    noisy = clean + bias + rng.normal(0.0, spec.noise_density * np.sqrt(fs_hz / 2.0), (n, 3))
    lsb = spec.lsb if spec.lsb is not None else 2.0 * spec.range / 65536.0
    return np.clip(np.round(noisy / lsb) * lsb, -spec.range, spec.range)


def _slip_series(t_s: np.ndarray, slip: "StrapSlip", t_slip: float) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3, 3) rotation R_slip(t) of the sensor on its segment (segment frame) and (N, 3) its rate in the
    segment frame, rad/s: a minimum-jerk turn of ``angle_deg`` about ``axis_seg`` from ``t_slip``."""
    u = np.asarray(slip.axis_seg, dtype=float)
    u = u / np.linalg.norm(u)
    x = np.clip((t_s - t_slip) / slip.duration_s, 0.0, 1.0)
    s, ds, _ = min_jerk(x)
    inside = (t_s > t_slip) & (t_s < t_slip + slip.duration_s)
    theta = slip.angle_deg * DEG * s
    rate = np.where(inside, slip.angle_deg * DEG * ds / slip.duration_s, 0.0)
    return Rotation.from_rotvec(theta[:, None] * u).as_matrix(), rate[:, None] * u


def _disturbance_ut(t_s: np.ndarray, d: "MagneticDisturbance", m_g: np.ndarray) -> np.ndarray:
    """(N,) ramp 0 → 1 of a magnetic disturbance (see :class:`MagneticDisturbance`) and its (3,) offset in µT
    (in the sensor or the global frame), multiplied out: (N, 3)."""
    ramp = np.clip((t_s - d.onset_s) / d.rise_s, 0.0, 1.0) if d.rise_s > 0 else (t_s >= d.onset_s).astype(float)
    if d.direction is not None:
        e = np.asarray(d.direction, dtype=float)
    else:  # horizontal, perpendicular to the field's horizontal part
        e = np.array([-m_g[1], m_g[0], 0.0])
    e = e / np.linalg.norm(e)
    return ramp[:, None] * (d.fraction * float(np.linalg.norm(m_g)) * e)


def _imu_readings(R_g_seg, omega_g, a_imu_g, R_seg_imu, m_g, settings, rng, extra_rate_imu=None,
                  disturbance=None) -> tuple[ImuRecording, np.ndarray]:
    """Sensor readings of one IMU, and (N,) where the true signal exceeded a range (clipped samples).

    R_seg_imu: (3, 3), or (N, 3, 3) for a sensor that turns on its segment (strap slip) with
    ``extra_rate_imu`` (N, 3) rad/s its rate relative to the segment, in the sensor frame.
    disturbance: a MagneticDisturbance of this sensor, or None."""
    R_imu_g = np.swapaxes(R_g_seg @ R_seg_imu, 1, 2)
    gyr = np.einsum("nij,nj->ni", R_imu_g, omega_g) / DEG
    if extra_rate_imu is not None:
        gyr = gyr + extra_rate_imu / DEG
    f = np.einsum("nij,nj->ni", R_imu_g, a_imu_g - np.array([0.0, 0.0, -GRAVITY_MPS2])) / 9.80665
    t = np.arange(R_g_seg.shape[0]) / settings.fs_hz
    gyr_m = _sensor(gyr, settings.gyro, settings.fs_hz, rng) * DEG
    acc_m = _sensor(f, settings.acc, settings.fs_hz, rng) * 9.80665
    mag_m = None
    if settings.with_mag:
        m_imu = np.einsum("nij,j->ni", R_imu_g, m_g)
        if disturbance is not None:
            off = _disturbance_ut(t, disturbance, m_g)
            m_imu = m_imu + (off if disturbance.carried else np.einsum("nij,nj->ni", R_imu_g, off))
        mag_m = _sensor(m_imu, settings.mag, settings.fs_hz, rng)
    clipped = (np.abs(gyr) >= settings.gyro.range).any(axis=1) | (np.abs(f) >= settings.acc.range).any(axis=1)
    return ImuRecording(t, gyr_m, acc_m, mag_m), clipped


def _dropped_rows(n: int, plans: list[ThrowPlan], settings: SimulationSettings,
                  rng: np.random.Generator) -> np.ndarray:
    """(N,) bool, True for samples the simulated radio link loses (one call per link: with
    ``independent_drops`` each sensor's radio has its own)."""
    drop = np.zeros(n, dtype=bool)
    fs = settings.fs_hz
    first = int(20 * fs)  # after the alignment trial
    for start in rng.integers(first, n - int(fs), settings.drop_bursts) if n > first + fs else []:
        drop[start:start + int(rng.integers(1, 6))] = True
    if settings.drop_in_acceleration:
        for p in plans:
            i = int(round((p.start_s + 1.25) * fs))
            drop[i:i + 3] = True
    return drop


def _skin_point(rng: np.random.Generator, length_m: float, along: tuple[float, float],
                radius_m: tuple[float, float]) -> np.ndarray:
    """(3,) a point on the skin of a segment: a fraction ``along`` of its length from the proximal joint, at a
    radius and an angle around the axis drawn uniformly."""
    a, r, phi = rng.uniform(*along), rng.uniform(*radius_m), rng.uniform(0.0, 2.0 * np.pi)
    return np.array([r * np.cos(phi), r * np.sin(phi), -a * length_m])


def random_athlete(rng: np.random.Generator, handedness: str, placement: str = "skin") -> Athlete:
    """A plausible adult thrower with IMUs off the segment axes (on the skin): at fixed skin points, the
    forearm's at the wrist's back ("wrist"), or anywhere around and along each segment ("random")."""
    body = float(rng.uniform(65, 100))
    la, lf = float(rng.uniform(0.27, 0.33)), float(rng.uniform(0.24, 0.29))
    p_ua, p_fa = np.array([0.045, 0.01, -0.55 * la]), np.array([0.0, 0.035, -0.6 * lf])
    if placement == "wrist":
        p_fa = np.array([0.0, -0.025, -0.92 * lf])
    elif placement == "random":
        p_ua = _skin_point(rng, la, (0.35, 0.75), (0.035, 0.05))
        p_fa = _skin_point(rng, lf, (0.35, 0.95), (0.025, 0.04))
    elif placement != "skin":
        raise ValueError(f"sensor_placement {placement!r}: choose skin, wrist or random")
    ua = segment_params(body, UPPER_ARM_DEFAULTS, length_m=la, sensor_position_m=p_ua)
    fa = segment_params(body, FOREARM_DEFAULTS, length_m=lf, sensor_position_m=p_fa)
    if handedness == "left":  # the left arm's skin point, mirrored into its own segment frame
        ua = replace(ua, sensor_position_m=ua.sensor_position_m * [-1, 1, 1])
        fa = replace(fa, sensor_position_m=fa.sensor_position_m * [-1, 1, 1])
    return Athlete(body_mass_kg=body, handedness=handedness, upper_arm=ua, forearm=fa)


def _lobe(t_s: np.ndarray, r: np.ndarray) -> dict:
    """Truth chain timing by the core's own definition, on a fine grid."""
    lobe = positive_lobe(t_s, r)
    return {"start_s": lobe.start_s, "end_s": lobe.end_s, "peak_s": lobe.peak_s, "peak_dps": lobe.peak_dps}


def _peak(t_s: np.ndarray, x: np.ndarray) -> dict:
    i = int(np.argmax(x))
    return {"value": float(x[i]), "time_s": float(t_s[i])}


def kinetics_truth(k_right: ArmKinematics, athlete: Athlete, ball_mass_kg: float, release_s: float,
                   handedness: str) -> dict:
    """Exact joint loads in the output contract's ``kinetics`` schema, from exact right-arm kinematics
    (the meanings are those of a right arm for both sides: IR torque about the arm's internal direction)."""
    right = athlete if handedness == "right" else Athlete(
        athlete.body_mass_kg, "right",
        replace(athlete.upper_arm, sensor_position_m=athlete.upper_arm.sensor_position_m * [-1, 1, 1]),
        replace(athlete.forearm, sensor_position_m=athlete.forearm.sensor_position_m * [-1, 1, 1]))
    ua, fa = right.upper_arm, right.forearm
    # exact centre-of-mass accelerations, with the "IMU" placed at each centre of mass (no lever arm)
    _, a_eb = point_kinematics(k_right.R_g_um, k_right.omega_um_g, k_right.alpha_um_g, k_right.p_shoulder_g,
                               k_right.a_shoulder_g, ua.r_distal_seg)
    _, a_cu = point_kinematics(k_right.R_g_um, k_right.omega_um_g, k_right.alpha_um_g, k_right.p_shoulder_g,
                               k_right.a_shoulder_g, ua.r_com_seg)
    _, a_cf = point_kinematics(k_right.R_g_fm, k_right.omega_fm_g, k_right.alpha_fm_g, np.zeros(3), a_eb,
                               fa.r_com_seg)
    motion = ArmMotion(k_right.R_g_um, k_right.R_g_fm, k_right.omega_um_g, k_right.omega_fm_g,
                       k_right.alpha_um_g, k_right.alpha_fm_g, a_cu, a_cf)
    ball = Ball(ball_mass_kg, default_ball_position(fa), k_right.t_s <= release_s)
    loads = joint_loads(motion, replace(ua, sensor_position_m=ua.r_com_seg),
                        replace(fa, sensor_position_m=fa.r_com_seg), ball, g_mps2=GRAVITY_MPS2)
    return kinetics_dict(k_right.t_s, loads)


def _truth_throw(index, plan, script, athlete, settings, t_s) -> dict:
    """Truth of one throw on the session samples inside [start − 0.3 s, end + 0.3 s]."""
    i0, i1 = np.searchsorted(t_s, [plan.start_s - 0.3, plan.end_s + 0.3])
    tt = t_s[i0:i1]
    k_right = arm_kinematics(script, tt, athlete)
    k = mirror_kinematics(k_right) if settings.handedness == "left" else k_right
    paths = joint_paths(k, athlete)
    origin = paths.p_shoulder_g[0]
    rates = anatomical_rates_truth(k, settings.handedness)
    fine_t = np.arange(plan.start_s - 0.05, plan.end_s + 0.05, 1.0 / 20000.0)
    kf = arm_kinematics(script, fine_t, athlete)
    if settings.handedness == "left":
        kf = mirror_kinematics(kf)
    fine = anatomical_rates_truth(kf, settings.handedness)
    timing = {TIMING_NAMES[n]: _lobe(fine_t, fine[n]) for n in ROTATION_NAMES}
    kinetics = kinetics_truth(k_right, athlete, settings.ball_mass_kg,
                              timing["upper_arm_internal_rotation"]["peak_s"], settings.handedness)
    kinetics["peaks"].update({f"{key}_dps": {"value": lobe["peak_dps"], "time_s": lobe["peak_s"]}
                              for key, lobe in timing.items()})
    return {
        "index": index, "start_s": float(tt[0]), "end_s": float(tt[-1]),
        "motion_start_s": plan.start_s, "motion_end_s": plan.end_s,
        "time_s": tt.tolist(),
        "rotations_dps": {n: rates[n].tolist() for n in ROTATION_NAMES},
        "timing": timing,
        "trajectory_m": {"shoulder": (paths.p_shoulder_g - origin).tolist(),
                         "elbow": (paths.p_elbow_g - origin).tolist(),
                         "wrist": (paths.p_wrist_g - origin).tolist()},
        "kinetics": kinetics,
        "quality": {},
    }


def simulate_session(settings: SimulationSettings = SimulationSettings()) -> SimulatedSession:
    """Simulate a whole session: recording, athlete and exact truth (see module docstring)."""
    rng = np.random.default_rng(settings.seed)
    athlete = random_athlete(rng, settings.handedness, settings.sensor_placement)
    script, plans, duration, _ = build_script(settings.n_throws, rng, settings.intensity, settings.first_rep_backward)
    t_s = np.arange(int(round(duration * settings.fs_hz))) / settings.fs_hz
    k = arm_kinematics(script, t_s, athlete)
    if settings.handedness == "left":
        k = mirror_kinematics(k)
    paths = joint_paths(k, athlete)
    R_seg_imu = {"upper_arm": Rotation.random(random_state=rng).as_matrix(),
                 "forearm": Rotation.random(random_state=rng).as_matrix()}
    heading = float(rng.uniform(0, 2 * np.pi))
    inc = settings.mag_inclination_deg * DEG
    m_g = settings.mag_field_ut * np.array([np.cos(inc) * np.sin(heading), np.cos(inc) * np.cos(heading),
                                            -np.sin(inc)])
    mount = {name: (R, None) for name, R in R_seg_imu.items()}
    slip_s = None
    if settings.strap_slip is not None:
        sl = settings.strap_slip
        slip_s = sl.time_s if sl.time_s is not None else plans[0].end_s + 0.8
        R_slip, rate_seg = _slip_series(t_s, sl, slip_s)
        R0 = R_seg_imu[sl.imu]
        R_t = R_slip @ R0
        mount[sl.imu] = (R_t, np.einsum("nji,nj->ni", R_t, rate_seg))   # the slip's rate, sensor frame
    dist = settings.mag_disturbance
    readings = {}
    for name, R_g_seg, w_g, a_g in (("upper_arm", k.R_g_um, k.omega_um_g, paths.a_imu_um_g),
                                    ("forearm", k.R_g_fm, k.omega_fm_g, paths.a_imu_fm_g)):
        R_m, extra = mount[name]
        readings[name] = _imu_readings(R_g_seg, w_g, a_g, R_m, m_g, settings, rng, extra,
                                       dist if dist is not None and dist.imu == name else None)
    (ua, clip_u), (fa, clip_f) = readings["upper_arm"], readings["forearm"]
    drop_u = _dropped_rows(t_s.size, plans, settings, rng)
    drop_f = _dropped_rows(t_s.size, plans, settings, rng) if settings.independent_drops else drop_u
    keep_u, keep_f = ~drop_u, ~drop_f
    keep = keep_u & keep_f           # the instants both files hold: the recording on one clock
    sub = lambda r, m: ImuRecording(r.t_s[m], r.gyr_rps[m], r.acc_mps2[m],  # noqa: E731
                                    None if r.mag_ut is None else r.mag_ut[m])
    files = {"upper_arm": sub(ua, keep_u), "forearm": sub(fa, keep_f)}
    ua, fa = sub(ua, keep), sub(fa, keep)
    throws = [_truth_throw(i, p, script, athlete, settings, t_s[keep]) for i, p in enumerate(plans)]
    for th in throws:  # where the simulator put drops and clipping
        i0, i1 = np.searchsorted(t_s, [th["start_s"], th["end_s"]])
        window = slice(i0, i1 + 1)
        th["quality"] = {"dropped_samples": int((~keep[window]).sum()),
                         "dropped_s": t_s[window][~keep[window]].tolist(),
                         "dropped_samples_per_imu": {"upper_arm": int((~keep_u[window]).sum()),
                                                     "forearm": int((~keep_f[window]).sum())},
                         "clipped_samples": int((clip_u | clip_f)[window].sum()),
                         "clipped_s": t_s[window][(clip_u | clip_f)[window]].tolist()}
    truth = {
        "sample_rate_hz": settings.fs_hz,
        "alignment": {seg: {"R_seg_imu": R.tolist()} for seg, R in R_seg_imu.items()},
        "throws": throws,
        "faults": {},
    }
    if settings.strap_slip is not None:
        sl = settings.strap_slip
        truth["faults"]["strap_slip"] = {"imu": sl.imu, "time_s": slip_s, "angle_deg": sl.angle_deg,
                                         "R_seg_imu_after": mount[sl.imu][0][-1].tolist()}
    if dist is not None:
        truth["faults"]["mag_disturbance"] = {"imu": dist.imu, "onset_s": dist.onset_s, "rise_s": dist.rise_s,
                                              "fraction": dist.fraction, "carried": dist.carried}
    return SimulatedSession(ArmRecording(ua, fa), athlete, truth, tuple(plans), files)
