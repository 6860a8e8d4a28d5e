"""Waypoint -> discrete action, with a scripted escape when a robot is stuck: see ``waypoint_follower.py``."""

from ncm_cli.controller.waypoint_follower import (  # noqa: F401
    Controller,
)

__all__ = ['Controller']
