"""Body segment parameters from the published tables (issue 11, item 4): the numbers below are typed in from the
papers, not from the module, so a mistyped table entry or a wrong combination fails here.

de Leva P. (1996) J Biomech 29(9):1223-1230, Table 4 (segment: length mm, mass %, CM % from the origin,
radii of gyration % sagittal / transverse / longitudinal):
  male (1741 mm, 73.0 kg):   upper arm 281.7, 2.71, 57.72, 28.5/26.9/15.8; forearm 268.9, 1.62, 45.74,
                             27.6/26.5/12.1; hand 86.2, 0.61, 79.00, 62.8/51.3/40.1
  female (1735 mm, 61.9 kg): upper arm 275.1, 2.55, 57.54, 27.8/26.0/14.8; forearm 264.3, 1.38, 45.59,
                             26.1/25.7/9.4; hand 78.0, 0.56, 74.74, 53.1/45.4/33.5
Winter, Biomechanics and Motor Control of Human Movement, Table 4.1 (Dempster): upper arm 0.028, 0.436,
ρ_cg 0.322 (ρ_proximal 0.542); forearm and hand 0.022, 0.682, ρ_cg 0.468 (ρ_proximal 0.827).
"""

from __future__ import annotations

import numpy as np
import pytest

from throwlab.motion.anthropometry import (
    BODY_TABLES,
    DE_LEVA_1996,
    FOREARM_DEFAULTS,
    UPPER_ARM_DEFAULTS,
    Body,
    SegmentGiven,
    build_athlete,
    combine_on_axis,
    default_height_m,
    length_from_height,
    segment_params,
)

EXACT = dict(rel=1e-12, abs=0.0)


def deleva_inertia(m, L, sag, trans, long_):
    """[Ixx, Iyy, Izz] from de Leva's radii: X medio-lateral (transverse), Y antero-posterior (sagittal)."""
    return m * (L * np.array([trans, sag, long_]) / 100.0) ** 2


def test_de_leva_table_4_for_its_own_mean_male_and_female():
    for sex, stature, mass, ua, fa in (
            ("male", 1.741, 73.0, (281.7, 2.71, 57.72, 28.5, 26.9, 15.8), (268.9, 1.62, 45.74, 27.6, 26.5, 12.1)),
            ("female", 1.735, 61.9, (275.1, 2.55, 57.54, 27.8, 26.0, 14.8), (264.3, 1.38, 45.59, 26.1, 25.7, 9.4))):
        a = build_athlete(mass, height_m=stature, sex=sex)
        u = a.upper_arm
        assert u.length_m == pytest.approx(ua[0] / 1000, **EXACT)           # de Leva's own mean length
        assert u.mass_kg == pytest.approx(ua[1] / 100 * mass, **EXACT)
        assert u.com_from_proximal_m == pytest.approx(ua[2] / 100 * ua[0] / 1000, **EXACT)
        np.testing.assert_allclose(u.inertia_com_kgm2, deleva_inertia(u.mass_kg, ua[0] / 1000, *ua[3:]), rtol=1e-12)
        assert a.forearm.length_m == pytest.approx(fa[0] / 1000, **EXACT)
        # a height not given is de Leva's sample stature: the same lengths
        assert build_athlete(mass, sex=sex).upper_arm.length_m == pytest.approx(ua[0] / 1000, **EXACT)
        assert default_height_m(sex) == stature


def test_a_177_m_73_kg_male_forearm_and_hand_by_the_parallel_axis_theorem():
    H, M = 1.77, 73.0
    a = build_athlete(M, height_m=H, sex="male")
    L_ua, L_fa, L_h = 0.2817 * H / 1.741, 0.2689 * H / 1.741, 0.0862 * H / 1.741
    u = a.upper_arm
    assert (u.length_m, u.mass_kg) == (pytest.approx(L_ua, **EXACT), pytest.approx(0.0271 * M, **EXACT))
    assert u.com_from_proximal_m == pytest.approx(0.5772 * L_ua, **EXACT)
    np.testing.assert_allclose(u.inertia_com_kgm2, deleva_inertia(0.0271 * M, L_ua, 28.5, 26.9, 15.8), rtol=1e-12)

    # forearm + hand, worked out by hand: hand COM on the forearm axis, 79.00 % of the hand beyond the wrist
    m_f, m_h = 0.0162 * M, 0.0061 * M
    c_f, c_h = 0.4574 * L_fa, L_fa + 0.7900 * L_h
    m = m_f + m_h
    c = (m_f * c_f + m_h * c_h) / m
    I_f, I_h = deleva_inertia(m_f, L_fa, 27.6, 26.5, 12.1), deleva_inertia(m_h, L_h, 62.8, 51.3, 40.1)
    I = I_f + I_h + np.array([1, 1, 0]) * (m_f * (c - c_f) ** 2 + m_h * (c_h - c) ** 2)
    f = a.forearm
    assert f.length_m == pytest.approx(L_fa, **EXACT)
    assert f.mass_kg == pytest.approx(m, **EXACT)
    assert f.com_from_proximal_m == pytest.approx(c, **EXACT)
    np.testing.assert_allclose(f.inertia_com_kgm2, I, rtol=1e-12)
    assert a.body_model.hand_length_m == pytest.approx(L_h, **EXACT)
    # the numbers themselves, to 4 digits (1.628 kg, 0.1846 m from the elbow = 0.675 of the forearm)
    assert (round(m, 4), round(c, 4), round(c / L_fa, 3)) == (1.6279, 0.1846, 0.675)


def test_combination_is_the_same_body_about_the_elbow():
    a = Body(1.2, 0.12, np.array([0.006, 0.007, 0.001]))
    b = Body(0.45, 0.33, np.array([0.0008, 0.001, 0.0005]))
    ab = combine_on_axis(a, b)
    assert ab.mass_kg == pytest.approx(1.65) and a.com_m < ab.com_m < b.com_m
    about_elbow = lambda x: x.inertia_com_kgm2 + x.mass_kg * x.com_m ** 2 * np.array([1, 1, 0])
    np.testing.assert_allclose(about_elbow(ab), about_elbow(a) + about_elbow(b), rtol=1e-12)
    np.testing.assert_allclose(combine_on_axis(b, a).inertia_com_kgm2, ab.inertia_com_kgm2, rtol=1e-12)


def test_dempster_via_winter_table_4_1():
    M, H = 73.0, 1.77
    a = build_athlete(M, height_m=H, sex="male", table="dempster_winter")
    u, f = a.upper_arm, a.forearm
    assert u.mass_kg == pytest.approx(0.028 * M, **EXACT) and f.mass_kg == pytest.approx(0.022 * M, **EXACT)
    assert u.com_from_proximal_m == pytest.approx(0.436 * u.length_m, **EXACT)
    assert f.com_from_proximal_m == pytest.approx(0.682 * f.length_m, **EXACT)
    for seg, rho in ((u, 0.322), (f, 0.468)):
        assert seg.inertia_com_kgm2[0] == seg.inertia_com_kgm2[1] == pytest.approx(seg.mass_kg * (rho * seg.length_m) ** 2,
                                                                                   **EXACT)
    # Winter's radii about the proximal joint follow by the parallel-axis theorem (to the table's 3 digits)
    for seg, com, rho_prox in ((u, 0.436, 0.542), (f, 0.682, 0.827)):
        I_prox = seg.inertia_com_kgm2[0] + seg.mass_kg * seg.com_from_proximal_m ** 2
        assert np.sqrt(I_prox / seg.mass_kg) / seg.length_m == pytest.approx(rho_prox, abs=1e-3)
    # no long-axis radius in Winter: de Leva's, per unit mass
    dl = build_athlete(M, height_m=H, sex="male")
    assert u.inertia_com_kgm2[2] / u.mass_kg == pytest.approx(dl.upper_arm.inertia_com_kgm2[2] / dl.upper_arm.mass_kg)
    assert f.inertia_com_kgm2[2] / f.mass_kg == pytest.approx(dl.forearm.inertia_com_kgm2[2] / dl.forearm.mass_kg)


def test_two_independent_tables_agree_on_the_forearm_with_hand():
    """de Leva's forearm + hand, combined here, against Dempster's measured forearm + hand (Winter): the same
    body within what two cadaver/scan samples differ by."""
    d, w = (build_athlete(73.0, sex="male", table=t).forearm for t in ("de_leva_1996", "dempster_winter"))
    assert d.mass_kg == pytest.approx(w.mass_kg, rel=0.03)                             # 2.23 % vs 2.2 %
    assert d.com_from_proximal_m / d.length_m == pytest.approx(0.682, abs=0.01)        # 0.675 vs 0.682
    rho = np.sqrt(d.inertia_com_kgm2[:2] / d.mass_kg) / d.length_m
    # 0.43-0.44 vs 0.468 (without the parallel-axis terms ρ would be 0.24-0.26)
    assert rho == pytest.approx([0.468, 0.468], rel=0.1)


def test_seed_table8_is_the_old_model_at_the_same_lengths():
    a = build_athlete(80.0, table="seed_table8", upper_arm=SegmentGiven(length_m=0.30),
                      forearm=SegmentGiven(length_m=0.26))
    for seg, d in ((a.upper_arm, UPPER_ARM_DEFAULTS), (a.forearm, FOREARM_DEFAULTS)):
        old = segment_params(80.0, d, length_m=seg.length_m)
        assert (seg.mass_kg, seg.com_from_proximal_m) == (old.mass_kg, old.com_from_proximal_m)
        np.testing.assert_array_equal(seg.inertia_com_kgm2, old.inertia_com_kgm2)
        np.testing.assert_array_equal(seg.sensor_position_m, old.sensor_position_m)
    assert a.upper_arm.mass_kg == pytest.approx(0.026 * 80) and a.forearm.com_from_proximal_m == pytest.approx(0.573 * 0.26)


def test_unspecified_sex_is_the_mean_of_the_two_columns():
    m, f, u = (DE_LEVA_1996[s] for s in ("male", "female", "unspecified"))
    for seg in ("upper_arm", "forearm", "hand"):
        for k in ("length_m", "mass_fraction", "com_fraction", "r_sagittal", "r_transverse", "r_longitudinal"):
            assert getattr(getattr(u, seg), k) == pytest.approx((getattr(getattr(m, seg), k)
                                                                 + getattr(getattr(f, seg), k)) / 2, **EXACT)
    assert u.stature_m == pytest.approx(1.738) and u.body_mass_kg == pytest.approx(67.45)
    a = build_athlete(70.0, height_m=1.80)
    assert a.upper_arm.mass_kg == pytest.approx(0.0263 * 70, **EXACT)
    assert a.upper_arm.length_m == pytest.approx(1.80 * 0.2784 / 1.738, **EXACT)


def test_what_is_given_is_measured_and_the_rest_follows_the_table():
    a = build_athlete(90.0, height_m=1.90, sex="female", table="de_leva_1996",
                      upper_arm=SegmentGiven(length_m=0.33, mass_kg=2.4),
                      forearm=SegmentGiven(sensor_position_m=np.array([0.01, 0.02, -0.2])))
    m = a.body_model
    assert (m.table, m.sex, m.height_m, m.height_source) == ("de_leva_1996", "female", 1.90, "measured")
    assert dict(m.sources) == {
        "upper_arm.length_m": "measured", "upper_arm.mass_kg": "measured",
        "upper_arm.com_from_proximal_m": "estimated", "upper_arm.inertia_com_kgm2": "estimated",
        "upper_arm.sensor_position_m": "estimated",
        "forearm.length_m": "estimated", "forearm.mass_kg": "estimated", "forearm.com_from_proximal_m": "estimated",
        "forearm.inertia_com_kgm2": "estimated", "forearm.sensor_position_m": "measured"}
    assert "height_m" not in m.estimated and "upper_arm.com_from_proximal_m" in m.estimated
    u = a.upper_arm
    assert u.length_m == 0.33 and u.mass_kg == 2.4
    assert u.com_from_proximal_m == pytest.approx(0.5754 * 0.33, **EXACT)
    # a measured mass with the table's radii
    np.testing.assert_allclose(u.inertia_com_kgm2, deleva_inertia(2.4, 0.33, 27.8, 26.0, 14.8), rtol=1e-12)
    assert a.forearm.length_m == pytest.approx(length_from_height("forearm", 1.90, "female"), **EXACT)
    np.testing.assert_array_equal(a.forearm.sensor_position_m, [0.01, 0.02, -0.2])
    assert u.sensor_position_m[2] == pytest.approx(-0.55 * 0.33)   # the default sensor position, unchanged


def test_every_table_gives_a_physical_arm_and_unknown_names_are_refused():
    for table in BODY_TABLES:
        for sex in ("male", "female", "unspecified"):
            a = build_athlete(75.0, height_m=1.8, sex=sex, table=table)
            for seg in (a.upper_arm, a.forearm):
                i = seg.inertia_com_kgm2
                assert (i > 0).all() and all(i[k] <= i[(k + 1) % 3] + i[(k + 2) % 3] for k in range(3))
                assert 0 < seg.com_from_proximal_m < seg.length_m
            assert 0.035 < (a.upper_arm.mass_kg + a.forearm.mass_kg) / 75.0 < 0.06
    with pytest.raises(ValueError, match="body table"):
        build_athlete(table="zatsiorsky")
    with pytest.raises(ValueError, match="sex"):
        build_athlete(sex="m")
