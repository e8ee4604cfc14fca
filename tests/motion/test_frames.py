"""Layer 3: frames-graph invariants (seed §3.1, Properties 1–5)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from throwlab.motion.frames import FrameGraph


def _arm_graph(seed: int, n: int = 5) -> tuple[FrameGraph, dict]:
    rots = {k: Rotation.random(n if k.startswith("g_") else None, random_state=seed + i).as_matrix()
            for i, k in enumerate(("g_imu_um", "g_imu_fm", "um_imu_um", "fm_imu_fm"))}
    g = FrameGraph()
    g.add_transform("g", "imu_um", rots["g_imu_um"])
    g.add_transform("g", "imu_fm", rots["g_imu_fm"])
    g.add_transform("um", "imu_um", rots["um_imu_um"])
    g.add_transform("fm", "imu_fm", rots["fm_imu_fm"])
    return g, rots


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=0, max_value=10_000))
def test_indirect_transforms_compose_along_the_chart(seed):
    g, r = _arm_graph(seed)
    R_um_fm = g.rotation("um", "fm")
    manual = r["um_imu_um"] @ np.swapaxes(r["g_imu_um"], 1, 2) @ r["g_imu_fm"] @ r["fm_imu_fm"].T  # eq. 52
    np.testing.assert_allclose(R_um_fm, manual, atol=1e-12)
    assert g.path("um", "fm") == ["fm", "imu_fm", "g", "imu_um", "um"]
    # orthonormal (Properties 3–4), inverse = transpose (Property 2)
    np.testing.assert_allclose(R_um_fm @ np.swapaxes(R_um_fm, 1, 2), np.broadcast_to(np.eye(3), (5, 3, 3)),
                               atol=1e-12)
    np.testing.assert_allclose(g.rotation("fm", "um"), np.swapaxes(R_um_fm, 1, 2), atol=1e-12)
    # composing through an intermediate frame gives the same as the direct query (Property 5)
    np.testing.assert_allclose(g.rotation("um", "g") @ g.rotation("g", "fm"), R_um_fm, atol=1e-12)
    np.testing.assert_allclose(g.rotation("g", "g"), np.eye(3))


def test_a_third_imu_is_one_node_and_two_edges():
    g, r = _arm_graph(3)
    R_g_itr = Rotation.random(5, random_state=9).as_matrix()
    R_tr_itr = Rotation.random(random_state=10).as_matrix()
    g.add_transform("g", "imu_tr", R_g_itr)
    g.add_transform("tr", "imu_tr", R_tr_itr)
    R_tr_um = g.rotation("tr", "um")
    manual = R_tr_itr @ np.swapaxes(R_g_itr, 1, 2) @ r["g_imu_um"] @ r["um_imu_um"].T
    np.testing.assert_allclose(R_tr_um, manual, atol=1e-12)


def test_unknown_or_unconnected_frames_are_refused():
    g, _ = _arm_graph(1)
    with pytest.raises(KeyError, match="unknown frame"):
        g.rotation("g", "trunk")
    g.add_frame("island")
    with pytest.raises(KeyError, match="no chain"):
        g.rotation("g", "island")
    with pytest.raises(ValueError, match="already defined"):
        g.add_transform("g", "imu_um", np.eye(3))
    with pytest.raises(ValueError, match="shape"):
        g.add_transform("a", "b", np.eye(4))
