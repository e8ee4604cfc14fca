"""Body-segment parameters of the throwing arm (seed §5.1, Tables 8–9, corrected per ERRATA).

Segment frames (CONVENTIONS.md): origin at the proximal joint centre (shoulder for the upper arm, elbow
for the forearm), Z from distal to proximal (up in the neutral posture), Y anterior, X lateral.
Distal joint centres therefore sit at ``[0, 0, -length_m]``.

Defaults, when ``session.json`` leaves a value out:
- mass = fraction of body mass (Dempster via the seed's Table 8): upper arm 2.6 %, forearm + hand 2.1 %;
- centre of mass at 43.7 % (upper arm) / 57.3 % (forearm + hand) of segment length from the proximal joint;
- inertia: a **uniform solid cylinder about its centre of mass** (not about the proximal joint, the seed's
  Table 9 mistake): transverse ``m (L²/12 + r²/4)``, longitudinal ``m r² / 2``, with radius
  ``r = radius_fraction * L`` (upper arm 0.15, forearm 0.12: typical arm circumferences);
- sensor on the segment's long axis at 55 % (upper arm) / 70 % (forearm) of its length from the
  proximal joint.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

Handedness = Literal["right", "left"]

DEFAULT_BODY_MASS_KG = 75.0


@dataclass(frozen=True)
class SegmentDefaults:
    """Population fractions used when a segment parameter is not given."""

    length_m: float
    mass_fraction: float
    com_fraction: float
    radius_fraction: float
    sensor_fraction: float


UPPER_ARM_DEFAULTS = SegmentDefaults(length_m=0.30, mass_fraction=0.026, com_fraction=0.437,
                                     radius_fraction=0.15, sensor_fraction=0.55)
FOREARM_DEFAULTS = SegmentDefaults(length_m=0.26, mass_fraction=0.021, com_fraction=0.573,
                                   radius_fraction=0.12, sensor_fraction=0.70)


@dataclass(frozen=True)
class SegmentParams:
    """One rigid arm segment, in its own segment frame (SI units).

    Attributes:
        length_m: proximal to distal joint centre (shoulder→elbow, elbow→wrist).
        mass_kg: segment mass (forearm includes the hand).
        com_from_proximal_m: distance of the centre of mass from the proximal joint along -Z.
        inertia_com_kgm2: (3,) principal moments about the centre of mass, segment axes (Ixx, Iyy, Izz).
        sensor_position_m: (3,) IMU position in the segment frame, from the proximal joint centre.
    """

    length_m: float
    mass_kg: float
    com_from_proximal_m: float
    inertia_com_kgm2: np.ndarray
    sensor_position_m: np.ndarray

    @property
    def r_com_seg(self) -> np.ndarray:
        """(3,) centre of mass in the segment frame (from the proximal joint), m."""
        return np.array([0.0, 0.0, -self.com_from_proximal_m])

    @property
    def r_distal_seg(self) -> np.ndarray:
        """(3,) distal joint centre in the segment frame, m."""
        return np.array([0.0, 0.0, -self.length_m])


def cylinder_inertia_com(mass_kg: float, length_m: float, radius_m: float) -> np.ndarray:
    """(3,) principal inertia of a uniform solid cylinder about its centre of mass, kg·m²."""
    transverse = mass_kg * (length_m**2 / 12.0 + radius_m**2 / 4.0)
    return np.array([transverse, transverse, 0.5 * mass_kg * radius_m**2])


def segment_params(
    body_mass_kg: float,
    defaults: SegmentDefaults,
    length_m: float | None = None,
    mass_kg: float | None = None,
    com_from_proximal_m: float | None = None,
    inertia_com_kgm2: np.ndarray | None = None,
    sensor_position_m: np.ndarray | None = None,
) -> SegmentParams:
    """Fill a segment's parameters, defaulting each missing one as the module docstring says."""
    L = defaults.length_m if length_m is None else float(length_m)
    m = defaults.mass_fraction * body_mass_kg if mass_kg is None else float(mass_kg)
    com = defaults.com_fraction * L if com_from_proximal_m is None else float(com_from_proximal_m)
    inertia = (cylinder_inertia_com(m, L, defaults.radius_fraction * L) if inertia_com_kgm2 is None
               else np.asarray(inertia_com_kgm2, dtype=float).reshape(3))
    sensor = (np.array([0.0, 0.0, -defaults.sensor_fraction * L]) if sensor_position_m is None
              else np.asarray(sensor_position_m, dtype=float).reshape(3))
    return SegmentParams(L, m, com, inertia, sensor)


@dataclass(frozen=True)
class Athlete:
    """The thrower: body mass, throwing side and the two segments of the throwing arm."""

    body_mass_kg: float = DEFAULT_BODY_MASS_KG
    handedness: Handedness = "right"
    upper_arm: SegmentParams = field(
        default_factory=lambda: segment_params(DEFAULT_BODY_MASS_KG, UPPER_ARM_DEFAULTS))
    forearm: SegmentParams = field(
        default_factory=lambda: segment_params(DEFAULT_BODY_MASS_KG, FOREARM_DEFAULTS))
