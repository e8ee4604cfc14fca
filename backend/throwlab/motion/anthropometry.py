"""Body-segment parameters of the throwing arm from a published table (seed §5.1; ERRATA Table 8/9).

Segment frames (CONVENTIONS.md): origin at the proximal joint centre (shoulder for the upper arm, elbow
for the forearm), Z from distal to proximal (up in the neutral posture), Y anterior, X lateral.
Distal joint centres therefore sit at ``[0, 0, -length_m]``. The forearm segment is the forearm **with the
hand** (one rigid body: the wrist is not measured).

Tables (:data:`BODY_TABLES`; the athlete's ``body_table``):

- ``"de_leva_1996"`` (the default): de Leva P. (1996) Adjustments to Zatsiorsky–Seluyanov's segment inertia
  parameters. J Biomech 29(9):1223–1230, **Table 4**, by sex (:data:`DE_LEVA_1996`). Per segment: mass as a
  fraction of body mass, centre of mass as a fraction of the segment length from its origin (upper arm:
  shoulder joint centre → elbow joint centre; forearm: elbow → wrist joint centre; hand: wrist joint
  centre → 3rd metacarpale), radii of gyration about the centre of mass as fractions of the length (sagittal,
  transverse, longitudinal), and the sample's mean lengths and stature (male 1741 mm / 73.0 kg, female
  1735 mm / 61.9 kg). The forearm + hand body combines de Leva's forearm and hand (:func:`combine_on_axis`,
  the parallel-axis theorem): the hand's centre of mass on the forearm's long axis beyond the wrist, at
  ``L_forearm + com_hand · L_hand`` from the elbow, with ``L_hand = L_forearm · 86.2 / 268.9`` (male;
  ``78.0 / 264.3`` female: de Leva's hand and forearm lengths), so a measured forearm carries its hand along.
- ``"dempster_winter"``: Dempster's cadaver data as tabulated by Winter D.A., Biomechanics and Motor Control of
  Human Movement (4th ed. 2009), **Table 4.1** (:data:`DEMPSTER_WINTER`): upper arm mass 0.028, centre of mass
  0.436 from the shoulder, radius of gyration about it 0.322; forearm and hand (elbow axis → ulnar styloid)
  0.022, 0.682, 0.468 (fractions of body mass and of the forearm's length). Winter gives one radius (about a
  transverse axis) and none about the long axis: transverse moments ``m (ρ_cg L)²`` about X and Y; the
  long-axis moment takes de Leva's longitudinal radius of gyration (the same combination as above).
- ``"seed_table8"``: the seed's Table 8 fractions (upper arm 2.6 % / centre of mass 43.7 %, forearm + hand
  2.1 % / 57.3 %) with a **uniform solid cylinder about its centre of mass** (not about the proximal joint, the
  seed's Table 9 mistake): transverse ``m (L²/12 + r²/4)``, longitudinal ``m r² / 2``, ``r = 0.15 L`` (upper
  arm) / ``0.12 L`` (forearm), typical arm circumferences (:data:`UPPER_ARM_DEFAULTS`,
  :data:`FOREARM_DEFAULTS`; the simulator's athletes use this table).

Axes of de Leva's radii: "sagittal" is about the antero-posterior axis (segment Y), "transverse" about the
medio-lateral axis (segment X), "longitudinal" about the long axis (segment Z). ``inertia_com_kgm2`` is
``[Ixx, Iyy, Izz] = m·[(r_transverse L)², (r_sagittal L)², (r_longitudinal L)²]``.

Every value is **measured** (given in ``session.json`` / the athlete record) or **estimated** (from the
table), one by one:

- lengths: measured, or ``height_m ·`` de Leva's segment length / stature for the sex (all three tables);
- mass: measured, or the table's fraction of body mass;
- centre of mass: measured, or the table's fraction of the length (a measured one leaves the table's moments
  about the centre of mass as they are);
- inertia: measured, or the table's radii; with a measured mass, the table's inertia per unit mass times it;
- sensor position: measured, or on the segment's long axis at 55 % (upper arm) / 70 % (forearm) of its length;
- height: measured, or de Leva's sample stature for the sex (then the lengths are de Leva's mean lengths);
- sex: ``"male"``, ``"female"`` or ``"unspecified"``: the mean of de Leva's male and female entries, column
  by column (lengths, stature, mass, centre of mass and radii fractions).

:class:`BodyModel` records the table, sex, height and the source of every value; it travels with the
:class:`Athlete` into the results.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

Handedness = Literal["right", "left"]
Sex = Literal["male", "female", "unspecified"]
BodyTable = Literal["de_leva_1996", "dempster_winter", "seed_table8"]
Source = Literal["measured", "estimated"]

BODY_TABLES: tuple[str, ...] = ("de_leva_1996", "dempster_winter", "seed_table8")
SEXES: tuple[str, ...] = ("male", "female", "unspecified")
DEFAULT_BODY_TABLE: BodyTable = "de_leva_1996"
DEFAULT_BODY_MASS_KG = 75.0

#: What each table is, for people (the result names it).
TABLE_CITATIONS = {
    "de_leva_1996": "de Leva 1996, J Biomech 29(9):1223-1230, Table 4 (adjusted Zatsiorsky-Seluyanov); "
                    "forearm and hand combined by the parallel-axis theorem",
    "dempster_winter": "Dempster via Winter, Biomechanics and Motor Control of Human Movement, Table 4.1; "
                       "long-axis radii of gyration from de Leva 1996",
    "seed_table8": "the seed's Table 8 mass and centre-of-mass fractions; uniform cylinders about the centre "
                   "of mass (radius 0.15 L upper arm, 0.12 L forearm)",
}

#: The parameters a segment has, in session.json's names.
SEGMENT_PARAMETERS: tuple[str, ...] = ("length_m", "mass_kg", "com_from_proximal_m", "inertia_com_kgm2",
                                       "sensor_position_m")
SEGMENTS: tuple[str, ...] = ("upper_arm", "forearm")


# ----------------------------------------------------------------------------------------------- tables


@dataclass(frozen=True)
class DeLevaSegment:
    """One row of de Leva (1996) Table 4 for one sex, as fractions (the table's percentages / 100).

    Attributes:
        length_m: the sample's mean segment length (the table's mm / 1000).
        mass_fraction: segment mass / body mass.
        com_fraction: centre of mass from the segment's origin (its proximal end), / length.
        r_sagittal, r_transverse, r_longitudinal: radii of gyration about the centre of mass, / length.
    """

    length_m: float
    mass_fraction: float
    com_fraction: float
    r_sagittal: float
    r_transverse: float
    r_longitudinal: float


@dataclass(frozen=True)
class DeLevaSex:
    """de Leva's Table 4 for one sex: the sample's stature and body mass, and the three arm segments."""

    stature_m: float
    body_mass_kg: float
    upper_arm: DeLevaSegment
    forearm: DeLevaSegment
    hand: DeLevaSegment


def _mean_row(a: DeLevaSegment, b: DeLevaSegment) -> DeLevaSegment:
    return DeLevaSegment(*((x + y) / 2.0 for x, y in zip(
        (a.length_m, a.mass_fraction, a.com_fraction, a.r_sagittal, a.r_transverse, a.r_longitudinal),
        (b.length_m, b.mass_fraction, b.com_fraction, b.r_sagittal, b.r_transverse, b.r_longitudinal))))


_DE_LEVA_MALE = DeLevaSex(
    stature_m=1.741, body_mass_kg=73.0,
    upper_arm=DeLevaSegment(0.2817, 0.0271, 0.5772, 0.285, 0.269, 0.158),
    forearm=DeLevaSegment(0.2689, 0.0162, 0.4574, 0.276, 0.265, 0.121),
    hand=DeLevaSegment(0.0862, 0.0061, 0.7900, 0.628, 0.513, 0.401))
_DE_LEVA_FEMALE = DeLevaSex(
    stature_m=1.735, body_mass_kg=61.9,
    upper_arm=DeLevaSegment(0.2751, 0.0255, 0.5754, 0.278, 0.260, 0.148),
    forearm=DeLevaSegment(0.2643, 0.0138, 0.4559, 0.261, 0.257, 0.094),
    hand=DeLevaSegment(0.0780, 0.0056, 0.7474, 0.531, 0.454, 0.335))

#: de Leva (1996) Table 4, upper arm, forearm and hand; "unspecified" = the mean of the two, column by column.
DE_LEVA_1996: dict[str, DeLevaSex] = {
    "male": _DE_LEVA_MALE,
    "female": _DE_LEVA_FEMALE,
    "unspecified": DeLevaSex(
        (_DE_LEVA_MALE.stature_m + _DE_LEVA_FEMALE.stature_m) / 2.0,
        (_DE_LEVA_MALE.body_mass_kg + _DE_LEVA_FEMALE.body_mass_kg) / 2.0,
        _mean_row(_DE_LEVA_MALE.upper_arm, _DE_LEVA_FEMALE.upper_arm),
        _mean_row(_DE_LEVA_MALE.forearm, _DE_LEVA_FEMALE.forearm),
        _mean_row(_DE_LEVA_MALE.hand, _DE_LEVA_FEMALE.hand)),
}


@dataclass(frozen=True)
class WinterSegment:
    """One row of Winter's Table 4.1 (Dempster): mass / body mass, centre of mass from the proximal end /
    length, and radii of gyration / length about the centre of mass and about the proximal end."""

    mass_fraction: float
    com_fraction: float
    rho_cg: float
    rho_proximal: float


#: Winter, Table 4.1: "upper arm" (glenohumeral axis / elbow axis) and "forearm and hand" (elbow axis /
#: ulnar styloid).
DEMPSTER_WINTER: dict[str, WinterSegment] = {
    "upper_arm": WinterSegment(0.028, 0.436, 0.322, 0.542),
    "forearm": WinterSegment(0.022, 0.682, 0.468, 0.827),
}


@dataclass(frozen=True)
class SegmentDefaults:
    """The seed's Table 8 fractions, the cylinder radius and the default sensor position of one segment."""

    length_m: float
    mass_fraction: float
    com_fraction: float
    radius_fraction: float
    sensor_fraction: float


UPPER_ARM_DEFAULTS = SegmentDefaults(length_m=0.30, mass_fraction=0.026, com_fraction=0.437,
                                     radius_fraction=0.15, sensor_fraction=0.55)
FOREARM_DEFAULTS = SegmentDefaults(length_m=0.26, mass_fraction=0.021, com_fraction=0.573,
                                   radius_fraction=0.12, sensor_fraction=0.70)

#: Plausible body heights (inclusive), m.
HEIGHT_RANGE_M = (1.0, 2.5)


def default_height_m(sex: Sex = "unspecified") -> float:
    """The height assumed when none is given: de Leva's sample stature for the sex (male 1.741 m, female
    1.735 m, unspecified 1.738 m), m."""
    return DE_LEVA_1996[sex].stature_m


def length_from_height(segment: str, height_m: float, sex: Sex = "unspecified") -> float:
    """A segment's length from body height, m: ``height_m`` times de Leva's mean length / stature for the sex.

    segment: "upper_arm", "forearm" (elbow → wrist joint centre) or "hand" (wrist → 3rd metacarpale)."""
    t = DE_LEVA_1996[sex]
    return float(height_m) * getattr(t, segment).length_m / t.stature_m


# ----------------------------------------------------------------------------------------------- segments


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
    """A segment by the seed's Table 8 and a cylinder (``defaults``), each missing value defaulted; the
    length defaults to ``defaults.length_m``. (The simulator's athletes; :func:`build_athlete` is the
    general entry.)"""
    L = defaults.length_m if length_m is None else float(length_m)
    m = defaults.mass_fraction * body_mass_kg if mass_kg is None else float(mass_kg)
    com = defaults.com_fraction * L if com_from_proximal_m is None else float(com_from_proximal_m)
    inertia = (cylinder_inertia_com(m, L, defaults.radius_fraction * L) if inertia_com_kgm2 is None
               else np.asarray(inertia_com_kgm2, dtype=float).reshape(3))
    sensor = (np.array([0.0, 0.0, -defaults.sensor_fraction * L]) if sensor_position_m is None
              else np.asarray(sensor_position_m, dtype=float).reshape(3))
    return SegmentParams(L, m, com, inertia, sensor)


@dataclass(frozen=True)
class Body:
    """A rigid body on a segment's long axis: mass, centre of mass (distance from the proximal joint) and
    principal moments about its centre of mass (Ixx, Iyy, Izz; Z the long axis). SI units."""

    mass_kg: float
    com_m: float
    inertia_com_kgm2: np.ndarray


def de_leva_body(row: DeLevaSegment, body_mass_kg: float, length_m: float, offset_m: float = 0.0) -> Body:
    """One de Leva segment of length ``length_m`` whose origin lies ``offset_m`` beyond the proximal joint."""
    m = row.mass_fraction * body_mass_kg
    r = np.array([row.r_transverse, row.r_sagittal, row.r_longitudinal]) * length_m
    return Body(m, offset_m + row.com_fraction * length_m, m * r**2)


def combine_on_axis(a: Body, b: Body) -> Body:
    """Two bodies whose centres of mass lie on the same (Z) axis as one: mass, centre of mass, and inertia
    about the joint centre of mass by the parallel-axis theorem (the transverse moments gain ``m d²``)."""
    m = a.mass_kg + b.mass_kg
    com = (a.mass_kg * a.com_m + b.mass_kg * b.com_m) / m
    shift = np.array([1.0, 1.0, 0.0])
    inertia = (a.inertia_com_kgm2 + a.mass_kg * (a.com_m - com) ** 2 * shift
               + b.inertia_com_kgm2 + b.mass_kg * (b.com_m - com) ** 2 * shift)
    return Body(m, com, inertia)


def table_body(table: BodyTable, segment: str, body_mass_kg: float, length_m: float,
               sex: Sex = "unspecified") -> Body:
    """The table's estimate of one segment ("upper_arm" or "forearm", the latter with the hand) of
    ``length_m`` for a body of ``body_mass_kg`` (module docstring)."""
    t = DE_LEVA_1996[sex]
    if segment == "upper_arm":
        de_leva = de_leva_body(t.upper_arm, body_mass_kg, length_m)
    else:
        hand_m = length_m * t.hand.length_m / t.forearm.length_m
        de_leva = combine_on_axis(de_leva_body(t.forearm, body_mass_kg, length_m),
                                  de_leva_body(t.hand, body_mass_kg, hand_m, offset_m=length_m))
    if table == "de_leva_1996":
        return de_leva
    if table == "dempster_winter":
        w = DEMPSTER_WINTER[segment]
        m = w.mass_fraction * body_mass_kg
        transverse = m * (w.rho_cg * length_m) ** 2
        longitudinal = m * de_leva.inertia_com_kgm2[2] / de_leva.mass_kg
        return Body(m, w.com_fraction * length_m, np.array([transverse, transverse, longitudinal]))
    if table == "seed_table8":
        d = UPPER_ARM_DEFAULTS if segment == "upper_arm" else FOREARM_DEFAULTS
        m = d.mass_fraction * body_mass_kg
        return Body(m, d.com_fraction * length_m, cylinder_inertia_com(m, length_m, d.radius_fraction * length_m))
    raise ValueError(f"unknown body table {table!r}; one of {', '.join(BODY_TABLES)}")


# ----------------------------------------------------------------------------------------------- athlete


@dataclass(frozen=True)
class SegmentGiven:
    """What is known of one segment (None: not measured, estimated from the table); session.json's units."""

    length_m: float | None = None
    mass_kg: float | None = None
    com_from_proximal_m: float | None = None
    inertia_com_kgm2: np.ndarray | None = None
    sensor_position_m: np.ndarray | None = None


@dataclass(frozen=True)
class BodyModel:
    """How an athlete's segment parameters were obtained (reported with the results).

    Attributes:
        table: the body table (:data:`BODY_TABLES`).
        sex: the table's sex ("unspecified": the mean of de Leva's male and female entries).
        height_m: the height used for lengths not measured, m.
        height_source: "measured" (given) or "estimated" (de Leva's sample stature for the sex).
        hand_length_m: the hand length combined into the forearm segment (wrist → 3rd metacarpale), m.
        sources: ``("upper_arm.mass_kg", "estimated")`` … for every segment parameter (SEGMENT_PARAMETERS).
    """

    table: BodyTable
    sex: Sex
    height_m: float
    height_source: Source
    hand_length_m: float
    sources: tuple[tuple[str, Source], ...]

    def source(self, path: str) -> Source:
        """"measured" or "estimated" for ``"height_m"`` or ``"<segment>.<parameter>"``."""
        if path == "height_m":
            return self.height_source
        return dict(self.sources)[path]

    @property
    def estimated(self) -> tuple[str, ...]:
        """The paths of the estimated values (``height_m`` and ``<segment>.<parameter>``), in order."""
        return (("height_m",) if self.height_source == "estimated" else ()) + tuple(
            p for p, s in self.sources if s == "estimated")


def _segment(segment: str, given: SegmentGiven, table: BodyTable, sex: Sex, height_m: float,
             body_mass_kg: float) -> tuple[SegmentParams, dict[str, Source]]:
    sources: dict[str, Source] = {k: "estimated" if getattr(given, k) is None else "measured"
                                  for k in SEGMENT_PARAMETERS}
    L = length_from_height(segment, height_m, sex) if given.length_m is None else float(given.length_m)
    est = table_body(table, segment, body_mass_kg, L, sex)
    m = est.mass_kg if given.mass_kg is None else float(given.mass_kg)
    com = est.com_m if given.com_from_proximal_m is None else float(given.com_from_proximal_m)
    inertia = (est.inertia_com_kgm2 * (m / est.mass_kg) if given.inertia_com_kgm2 is None
               else np.asarray(given.inertia_com_kgm2, dtype=float).reshape(3).copy())
    d = UPPER_ARM_DEFAULTS if segment == "upper_arm" else FOREARM_DEFAULTS
    sensor = (np.array([0.0, 0.0, -d.sensor_fraction * L]) if given.sensor_position_m is None
              else np.asarray(given.sensor_position_m, dtype=float).reshape(3).copy())
    return SegmentParams(L, m, com, inertia, sensor), sources


@dataclass(frozen=True)
class Athlete:
    """The thrower: body mass, throwing side, the two segments of the throwing arm, and how the segments'
    values were obtained (``body_model``; None: given as they are by the caller, e.g. the simulator's truth).

    ``Athlete()`` holds the values of :func:`build_athlete` with nothing given (de Leva 1996, sex unspecified,
    75 kg, 1.738 m); use :func:`build_athlete` for an athlete whose ``body_model`` says so."""

    body_mass_kg: float = DEFAULT_BODY_MASS_KG
    handedness: Handedness = "right"
    upper_arm: SegmentParams = field(default_factory=lambda: build_athlete().upper_arm)
    forearm: SegmentParams = field(default_factory=lambda: build_athlete().forearm)
    body_model: BodyModel | None = None


def build_athlete(body_mass_kg: float = DEFAULT_BODY_MASS_KG, handedness: Handedness = "right",
                  height_m: float | None = None, sex: Sex = "unspecified",
                  table: BodyTable = DEFAULT_BODY_TABLE, upper_arm: SegmentGiven = SegmentGiven(),
                  forearm: SegmentGiven = SegmentGiven()) -> Athlete:
    """An athlete from what is known of them, the rest estimated from ``table`` (module docstring).

    Args:
        body_mass_kg: kg. handedness: the throwing arm.
        height_m: body height, m (None: de Leva's sample stature for ``sex``).
        sex: "male", "female" or "unspecified". table: one of :data:`BODY_TABLES`.
        upper_arm, forearm: the measured values (None fields are estimated).

    Returns:
        Athlete with ``body_model`` naming the table and the source of every value.

    Raises:
        ValueError: an unknown table or sex.
    """
    if table not in BODY_TABLES:
        raise ValueError(f"unknown body table {table!r}; one of {', '.join(BODY_TABLES)}")
    if sex not in SEXES:
        raise ValueError(f"unknown sex {sex!r}; one of {', '.join(SEXES)}")
    h = default_height_m(sex) if height_m is None else float(height_m)
    segs, sources = {}, []
    for name, given in (("upper_arm", upper_arm), ("forearm", forearm)):
        segs[name], src = _segment(name, given, table, sex, h, float(body_mass_kg))
        sources += [(f"{name}.{k}", v) for k, v in src.items()]
    t = DE_LEVA_1996[sex]
    hand = segs["forearm"].length_m * t.hand.length_m / t.forearm.length_m
    model = BodyModel(table, sex, h, "estimated" if height_m is None else "measured", hand, tuple(sources))
    return Athlete(float(body_mass_kg), handedness, segs["upper_arm"], segs["forearm"], model)
