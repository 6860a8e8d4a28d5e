"""Geodesic distances on the fused map with the Fast Marching Method: ``oracle.py`` (the
fields the planners read), ``marching.py`` (the compiled march, scikit-fmm's values bit for bit)."""

from ncm_cli.geodesic.oracle import (  # noqa: F401
    disk,
    fmm_distance,
    coarsen_any,
    close_3x3_valid,
    GeodesicSettings,
    GeodesicOracle,
)

__all__ = ['disk', 'fmm_distance', 'coarsen_any', 'close_3x3_valid', 'GeodesicSettings', 'GeodesicOracle']
