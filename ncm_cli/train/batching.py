"""Mini-batches of decisions that differ in size (graphs): evaluated in chunks of similar-sized
ones padded together, each chunk's padded size bounded (``train.chunk_elements``). PPO, the
warm start and ``ncm bench learn`` cut their batches so.
"""

from __future__ import annotations

import numpy as np
import torch

from ncm_cli.ncm.graph import GraphInput


def graph_cost(g: GraphInput, heads: int, edge_hidden: int) -> int:
    """Roughly the largest activation count of one graph (frontier attention, edge MLPs)."""
    nr, nf, nw, ng = g.sizes()
    return nf * nf * heads + (nf * ng + nr * nf + nr * nw) * edge_hidden + 1


def chunks(indices: np.ndarray, costs: np.ndarray, budget: int) -> list[np.ndarray]:
    """Split ``indices`` into groups of similar cost whose padded size stays under ``budget``."""
    order = indices[np.argsort(-costs[indices], kind="stable")]
    out, current, top = [], [], 0
    for i in order:
        if current and top * (len(current) + 1) > budget:
            out.append(np.array(current))
            current = []
        if not current:
            top = int(costs[i])
        current.append(int(i))
    if current:
        out.append(np.array(current))
    return out


def padded_actions(actions: list[np.ndarray]) -> torch.Tensor:
    n = max(len(a) for a in actions)
    out = np.full((len(actions), n), -1, dtype=np.int64)
    for b, a in enumerate(actions):
        out[b, : len(a)] = a
    return torch.from_numpy(out)
