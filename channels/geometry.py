"""Geometric graphs: the point pairs within a radius, found through a grid of cells."""

from __future__ import annotations

import numpy as np

_NEAR = ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1))
"""Cell offsets whose pairs a cell tests: itself and half its neighbours (each pair once)."""


def pairs_within(pos: np.ndarray, radius: float) -> set[tuple[int, int]]:
    """Pairs within ``radius``, found through cells of side ``radius`` (a pair can only join
    points of the same or adjacent cells), so the work grows with the links, not with n^2."""
    cells = np.floor(pos / radius).astype(np.int64)
    buckets: dict[tuple[int, int], np.ndarray] = {}
    if len(pos):
        _, first, inverse = np.unique(cells, axis=0, return_index=True, return_inverse=True)
        order = np.argsort(inverse.ravel(), kind="stable")  # point ids grouped by cell, sorted
        bounds = np.cumsum(np.bincount(inverse.ravel()))[:-1]
        for start, ids in zip(first, np.split(order, bounds), strict=True):
            buckets[(int(cells[start, 0]), int(cells[start, 1]))] = ids
    edges: set[tuple[int, int]] = set()
    for (cx, cy), here in buckets.items():
        for dx, dy in _NEAR:
            there = buckets.get((cx + dx, cy + dy))
            if there is None:
                continue
            if (dx, dy) == (0, 0):
                iu, ju = np.triu_indices(len(here), k=1)
                a, b = here[iu], here[ju]
            else:
                a, b = np.repeat(here, len(there)), np.tile(there, len(here))
            u, v = np.minimum(a, b), np.maximum(a, b)
            near = np.linalg.norm(pos[u] - pos[v], axis=-1) <= radius
            edges.update(zip(u[near].tolist(), v[near].tolist(), strict=True))
    return edges
