"""Frontier cells (open cells next to unknown space) and the pooled frontier nodes: see ``extract.py``."""

from ncm_cli.frontiers.extract import (  # noqa: F401
    frontier_mask,
    extract_frontiers,
    is_frontier,
)

__all__ = ['frontier_mask', 'extract_frontiers', 'is_frontier']
