"""Row-wise sums, lengths, cross products and cross-product matrices of (N, 3) arrays.

numpy's reductions over a short last axis (``v.sum(axis=1)``, ``np.linalg.norm(v, axis=1)`` on (N, 3)) cost
about 20–30 ns per row, which dominates a session's still detection and shows in every throw. Adding the
three columns is the same arithmetic, in the same order (bitwise equal results), at a tenth of the cost.
``np.cross`` spends more on moving axes than on the arithmetic for a throw's few hundred rows; the
component formula is the same arithmetic (bitwise equal) at half the cost.
"""

from __future__ import annotations

import numpy as np


def row_sum(v: np.ndarray) -> np.ndarray:
    """(N,) sum of each row of (N, 3) ``v``."""
    return v[:, 0] + v[:, 1] + v[:, 2]


def row_norm(v: np.ndarray) -> np.ndarray:
    """(N,) Euclidean length of each row of (N, 3) ``v`` (equal to ``np.linalg.norm(v, axis=1)``)."""
    return np.sqrt(row_sum(v * v))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 3) row-wise ``a × b`` of (N, 3) or (3,) ``a`` and ``b`` (equal to ``np.cross(a, b)``)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def skew(w: np.ndarray) -> np.ndarray:
    """(N, 3, 3) the cross-product matrices [w×] of (N, 3) ``w`` ([w×] v = w × v)."""
    z = np.zeros(w.shape[0])
    return np.stack([np.stack([z, -w[:, 2], w[:, 1]], 1), np.stack([w[:, 2], z, -w[:, 0]], 1),
                     np.stack([-w[:, 1], w[:, 0], z], 1)], 1)
