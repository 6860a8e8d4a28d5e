"""Geodesic distances on the fused map with the Fast Marching Method (scikit-fmm): see ``oracle.py``."""

from ncm_cli.geodesic.oracle import (  # noqa: F401
    disk,
    fmm_distance,
    coarsen_any,
    close_3x3_valid,
    GeodesicSettings,
    GeodesicOracle,
)

__all__ = ['disk', 'fmm_distance', 'coarsen_any', 'close_3x3_valid', 'GeodesicSettings', 'GeodesicOracle']
