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
        pos = rng.random((n, 2))
        d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
        edges = {(u, v) for u in range(n) for v in range(u + 1, n) if d[u, v] <= cfg.radius}
    elif kind == "edges":
        edges = {(min(u, v), max(u, v)) for u, v in cfg.edges}
    else:  # pragma: no cover - the config rejects other kinds
        raise ValueError(f"kind: unknown topology {kind!r}")
    return sorted(edges)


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
