"""Depth images + poses of every robot -> one fused occupancy grid (explored / occupied): see ``mapper.py``."""

from ncm_cli.mapping.mapper import (  # noqa: F401
    Mapper,
)

__all__ = ['Mapper']
