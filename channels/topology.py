"""Build neighbour lists from a topology config and check connectivity."""

from __future__ import annotations

import numpy as np

from channels.config import TopologyConfig

Neighbours = tuple[tuple[int, ...], ...]


def edge_list(cfg: TopologyConfig) -> list[tuple[int, int]]:
    """Undirected edges (u < v) of the configured graph, sorted."""
    return sorted(cfg.edge_pairs())


def pairs_to_test(cfg: TopologyConfig) -> int:
    """About how many point pairs building the graph tests (geometric), or its links."""
    return cfg.pairs_to_test()


MAX_PAIRS = 200_000_000
"""The most point pairs a geometric topology may test (a few minutes and GiB to build)."""


def check(cfg: TopologyConfig) -> None:
    """Raise ``ValueError`` ("field: problem") if the topology cannot be built or is
    disconnected, without building a graph that a rule describes (cheap for any n)."""
    if cfg.CONNECTED_BY_RULE:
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
