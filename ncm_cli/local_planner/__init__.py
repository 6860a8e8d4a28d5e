"""Local planner: an FMM field from the goal over the fused map -> the robot's next waypoint: see ``field_planner.py``."""

from ncm_cli.local_planner.field_planner import (  # noqa: F401
    OK,
    REACHED,
    UNREACHABLE,
    BLOCKED,
    fmm_travel_time,
    LocalPlanner,
)

__all__ = ['OK', 'REACHED', 'UNREACHABLE', 'BLOCKED', 'fmm_travel_time', 'LocalPlanner']
