"""The coordinate flow chart (seed §3.1–3.2) as a frames graph.

Frames are nodes; each *direct* transform (seed Fig. 15) is an edge holding ``R_to_from`` over time: an initial
rotation and its instantaneous series (a constant rotation — an alignment, eq. 13 — is a series of one that
broadcasts). The reverse direction is the transpose (Property 2). An *indirect* transform (Fig. 16, eq. 8) is
composed along the path that a breadth-first search finds (Property 5). The throwing arm's chart (Fig. 17):

    imu_um ──► g ◄── imu_fm          (strapdown attitude series, §3.4)
      │                 │
      ▼                 ▼
      um                fm           (alignment, §3.3, constant)

A third IMU (say on the trunk) is one more node and two edges; nothing else changes.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class FrameGraph:
    """Frames and direct transforms; ``rotation(to, frm)`` composes any indirect one.

    Rotations are numpy arrays, (3, 3) constant or (N, 3, 3) series, all series of one graph on one clock.
    """

    def __init__(self) -> None:
        self._edges: dict[str, dict[str, np.ndarray]] = {}

    @property
    def frames(self) -> tuple[str, ...]:
        return tuple(self._edges)

    def add_frame(self, name: str) -> None:
        self._edges.setdefault(name, {})

    def add_transform(self, to: str, frm: str, R_to_from: np.ndarray) -> None:
        """Add the direct transform ``R_to_from`` ((3,3) or (N,3,3)); its reverse is implied."""
        R = np.asarray(R_to_from, dtype=float)
        if R.shape[-2:] != (3, 3) or R.ndim not in (2, 3):
            raise ValueError(f"R_{to}_{frm} must have shape (3, 3) or (N, 3, 3), got {R.shape}")
        self.add_frame(to)
        self.add_frame(frm)
        if frm in self._edges[to]:
            raise ValueError(f"transform {frm} → {to} already defined")
        self._edges[to][frm] = R
        self._edges[frm][to] = np.swapaxes(R, -1, -2)

    def path(self, to: str, frm: str) -> list[str]:
        """Frames visited from ``frm`` to ``to`` (inclusive), shortest first; KeyError if unconnected."""
        for f in (to, frm):
            if f not in self._edges:
                raise KeyError(f"unknown frame {f!r}; known: {', '.join(self._edges)}")
        parent: dict[str, str | None] = {frm: None}
        queue = deque([frm])
        while queue:
            node = queue.popleft()
            if node == to:
                break
            for nxt in self._edges[node]:
                if nxt not in parent:
                    parent[nxt] = node
                    queue.append(nxt)
        if to not in parent:
            raise KeyError(f"no chain of transforms from {frm!r} to {to!r}")
        out = [to]
        while parent[out[-1]] is not None:
            out.append(parent[out[-1]])
        return out[::-1]

    def rotation(self, to: str, frm: str) -> np.ndarray:
        """R_to_from, composed along the path (eq. 8): ``R_to_frm = R_to_k … R_2_1 R_1_frm``."""
        nodes = self.path(to, frm)
        edges = [self._edges[b][a] for a, b in zip(nodes[:-1], nodes[1:])]
        if not edges:
            return np.eye(3)
        R = np.array(edges[0], order="C")  # a new array, never the stored edge itself
        for E in edges[1:]:
            if E.ndim == 3 and R.ndim == 2:  # series · constant: all 3N rows of the series times R at once
                R = (np.ascontiguousarray(E).reshape(-1, 3) @ R).reshape(E.shape)  # (a fifth of E @ R's time)
            else:
                R = E @ R
        return R
