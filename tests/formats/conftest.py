"""Shared helpers for the reader/writer tests: synthetic recordings and CSV text.

Helpers are handed out as session-scoped fixtures (not imported), so this file never clashes with another
package's ``conftest`` module.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from throwlab.formats.xio_csv import XIO_COLUMNS, XIO_COLUMNS_NO_MAG
from throwlab.motion.recording import ArmRecording, ImuRecording

#: The team's shared folder lies beside the repository (CI lays a copy there); THROWLAB_SHARED overrides.
SHARED_DIR = Path(os.environ.get("THROWLAB_SHARED", Path(__file__).resolve().parents[3] / "shared"))
XIO_SAMPLE = SHARED_DIR / "data" / "formats" / "xio_fusion" / "sensor_data.csv"
HEADER_MAG = ",".join(XIO_COLUMNS)
HEADER_NO_MAG = ",".join(XIO_COLUMNS_NO_MAG)


@pytest.fixture
def xio_sample() -> Path:
    if not XIO_SAMPLE.exists():
        pytest.fail(f"vendor sample not found at {XIO_SAMPLE}: put the shared folder beside the repository "
                    "or set THROWLAB_SHARED")
    return XIO_SAMPLE


def make_imu(n: int = 50, fs_hz: float = 100.0, mag: bool = True, seed: int = 0, t0_s: float = 0.0) -> ImuRecording:
    """A plausible random IMU recording: (n,) times at fs_hz, rad/s, m/s², µT."""
    rng = np.random.default_rng(seed)
    t_s = t0_s + np.arange(n) / fs_hz
    gyr = rng.normal(0.0, 5.0, (n, 3))
    acc = rng.normal(0.0, 20.0, (n, 3))
    mag_ut = rng.normal(0.0, 40.0, (n, 3)) if mag else None
    return ImuRecording(t_s, gyr, acc, mag_ut)


def make_arm(n: int = 50, fs_hz: float = 100.0, mag: bool = True) -> ArmRecording:
    up = make_imu(n, fs_hz, mag, seed=1)
    fo = make_imu(n, fs_hz, mag, seed=2)
    return ArmRecording(upper_arm=up, forearm=ImuRecording(up.t_s.copy(), fo.gyr_rps, fo.acc_mps2, fo.mag_ut))


def csv_rows(n: int = 5, mag: bool = True, dt_s: float = 0.01) -> list[str]:
    """Simple valid data rows (file units) as text, one per sample."""
    rows = []
    for i in range(n):
        vals = [f"{i * dt_s:.7f}"] + [f"{0.5 * (i % 10_000) + j:.6g}" for j in range(9 if mag else 6)]
        rows.append(",".join(vals))
    return rows


def csv_text(rows: list[str], header: str = HEADER_MAG) -> bytes:
    return ("\n".join([header, *rows]) + "\n").encode()


def assert_same_imu(a: ImuRecording, b: ImuRecording, rtol: float = 0.0, atol_t_s: float = 0.0) -> None:
    np.testing.assert_allclose(a.t_s, b.t_s, rtol=0, atol=atol_t_s)
    np.testing.assert_allclose(a.gyr_rps, b.gyr_rps, rtol=rtol, atol=0)
    np.testing.assert_allclose(a.acc_mps2, b.acc_mps2, rtol=rtol, atol=0)
    assert a.has_mag == b.has_mag
    if a.has_mag:
        np.testing.assert_allclose(a.mag_ut, b.mag_ut, rtol=rtol, atol=0)


class Helpers:
    """Namespace of the helpers above, for the ``h`` fixture."""

    XIO_SAMPLE = XIO_SAMPLE
    HEADER_MAG = HEADER_MAG
    HEADER_NO_MAG = HEADER_NO_MAG
    make_imu = staticmethod(make_imu)
    make_arm = staticmethod(make_arm)
    csv_rows = staticmethod(csv_rows)
    csv_text = staticmethod(csv_text)
    assert_same_imu = staticmethod(assert_same_imu)


@pytest.fixture(scope="session")
def h() -> type[Helpers]:
    return Helpers
