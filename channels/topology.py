"""Build neighbour lists from a topology config and check connectivity."""

from __future__ import annotations

import math

import numpy as np

from channels.config import TopologyConfig

Neighbours = tuple[tuple[int, ...], ...]


def _grid_shape(cfg: TopologyConfig) -> tuple[int, int]:
    n = cfg.n_agents
    if cfg.rows is not None and cfg.cols is not None:
        return cfg.rows, cfg.cols
    if cfg.rows is not None:
        if n % cfg.rows:
            raise ValueError(f"rows: {n} agents do not fill {cfg.rows} rows")
        return cfg.rows, n // cfg.rows
    if cfg.cols is not None:
        if n % cfg.cols:
            raise ValueError(f"cols: {n} agents do not fill {cfg.cols} columns")
        return n // cfg.cols, cfg.cols
    side = math.isqrt(n)
    if side * side != n:
        raise ValueError(f"rows: {n} agents are not a square grid; give rows and cols")
    return side, side


def edge_list(cfg: TopologyConfig) -> list[tuple[int, int]]:
    """Undirected edges (u < v) of the configured graph."""
    n = cfg.n_agents
    edges: set[tuple[int, int]] = set()
    kind = cfg.kind
    if kind == "full":
        edges = {(u, v) for u in range(n) for v in range(u + 1, n)}
    elif kind == "line":
        edges = {(u, u + 1) for u in range(n - 1)}
    elif kind == "ring":
        edges = {(u, u + 1) for u in range(n - 1)}
        if n > 2:
            edges.add((0, n - 1))
    elif kind == "star":
        edges = {(0, v) for v in range(1, n)}
    elif kind == "grid":
        rows, cols = _grid_shape(cfg)
        for r in range(rows):
            for c in range(cols):
                u = r * cols + c
                if c + 1 < cols:
                    edges.add((u, u + 1))
                if r + 1 < rows:
                    edges.add((u, u + cols))
    elif kind == "geometric":
        rng = np.random.default_rng(cfg.placement_seed)
        edges = _geometric_edges(rng.random((n, 2)), cfg.radius)
    elif kind == "edges":
        edges = {(min(u, v), max(u, v)) for u, v in cfg.edges}
    else:  # pragma: no cover - the config rejects other kinds
        raise ValueError(f"kind: unknown topology {kind!r}")
    return sorted(edges)


_NEAR = ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1))
"""Cell offsets whose pairs a cell tests: itself and half its neighbours (each pair once)."""


def _geometric_edges(pos: np.ndarray, radius: float) -> set[tuple[int, int]]:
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


def pairs_to_test(cfg: TopologyConfig) -> int:
    """About how many point pairs building the graph tests (geometric), or its links."""
    n = cfg.n_agents
    if cfg.kind == "geometric":  # pairs in the same or adjacent cells of side radius
        return int(n * n * min(1.0, 4.5 * cfg.radius * cfg.radius)) // 2
    if cfg.kind == "full":
        return n * (n - 1) // 2
    if cfg.kind == "edges":
        return len(cfg.edges)
    return 2 * n


MAX_PAIRS = 200_000_000
"""The most point pairs a geometric topology may test (a few minutes and GiB to build)."""

CONNECTED_BY_RULE = frozenset({"full", "line", "ring", "star", "grid"})
"""Topology kinds connected by construction: validating them needs no graph."""


def check(cfg: TopologyConfig) -> None:
    """Raise ``ValueError`` ("field: problem") if the topology cannot be built or is
    disconnected, without building a graph that a rule describes (cheap for any n)."""
    if cfg.kind == "grid":
        _grid_shape(cfg)
    if cfg.kind in CONNECTED_BY_RULE:
        return
    neighbours(cfg)


def neighbours(cfg: TopologyConfig) -> Neighbours:
    """Sorted neighbour tuples per node; raises when disconnected unless allowed."""
    n = cfg.n_agents
    adj: list[set[int]] = [set() for _ in range(n)]
    for u, v in edge_list(cfg):
        adj[u].add(v)
        adj[v].add(u)
    if not cfg.allow_disconnected and n > 1:
        parts = components(adj)
        if len(parts) > 1:
            lonely = sorted(parts[1])[:5]
            raise ValueError(
                f"kind: the {cfg.kind} topology is disconnected ({len(parts)} parts; e.g. nodes "
                f"{lonely} cannot reach node 0); set allow_disconnected: true to accept it"
            )
    return tuple(tuple(sorted(a)) for a in adj)


def hop_distances(cfg: TopologyConfig) -> np.ndarray:
    """``[D, D]`` int array: the fewest hops from node i to node j (0 on the diagonal, -1
    where j cannot be reached), a breadth-first search from every node."""
    nb = neighbours(cfg)
    n = len(nb)
    out = np.full((n, n), -1, dtype=np.int64)
    for src in range(n):
        out[src, src] = 0
        frontier, d = [src], 0
        while frontier:
            d += 1
            nxt = []
            for u in frontier:
                for v in nb[u]:
                    if out[src, v] < 0:
                        out[src, v] = d
                        nxt.append(v)
            frontier = nxt
    return out


def components(adj: list[set[int]]) -> list[set[int]]:
    seen: set[int] = set()
    parts: list[set[int]] = []
    for start in range(len(adj)):
        if start in seen:
            continue
        part = {start}
        stack = [start]
        while stack:
            u = stack.pop()
            for v in adj[u]:
                if v not in part:
                    part.add(v)
                    stack.append(v)
        seen |= part
        parts.append(part)
    return parts
