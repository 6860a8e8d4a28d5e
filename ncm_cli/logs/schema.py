"""What an ncm episode log contains: topic names, map cell codes and the JSON schemas.

Shared by the writer and the reader so that the two never drift apart. The protobuf topics use
Foxglove's standard schemas, so Foxglove opens a log with no plugin; the JSON topics carry what
has no standard schema (metrics, metadata, the end of the episode).
"""

from __future__ import annotations

import json

FORMAT = "ncm-episode-log"
FORMAT_VERSION = 1
PROFILE = ""  # no ROS profile: the protobuf + JSON channels are self-describing
METADATA_NAME = "ncm_episode"  # MCAP Metadata record, written outside chunks at once

MAP_FRAME = "map"


def robot_frame(i: int) -> str:
    return f"robot_{i}"


# Protobuf (Foxglove) topics
TOPIC_MAP = "/map"  # foxglove.Grid: fused map, RGBA + state fields
TOPIC_GROUND_TRUTH = "/scene/ground_truth"  # foxglove.Grid: the scene, once at t=0
TOPIC_TF = "/tf"  # foxglove.FrameTransforms: map -> robot_i, every step
TOPIC_ROBOTS = "/robots"  # foxglove.SceneUpdate: robot bodies (in their own frames), once
TOPIC_FRONTIERS = "/frontiers"  # foxglove.SceneUpdate: frontier nodes, each planning cycle
TOPIC_GOALS = "/goals"  # foxglove.SceneUpdate: assigned goals, each planning cycle
TOPIC_TRAJECTORIES = "/trajectories"  # foxglove.SceneUpdate: trajectory lines so far


def topic_path(i: int) -> str:  # foxglove.PosesInFrame: robot -> waypoint -> goal, every step
    return f"/robot_{i}/path"


def topic_depth(i: int) -> str:  # foxglove.RawImage 32FC1, with log.depth
    return f"/robot_{i}/depth"


# JSON topics
TOPIC_EPISODE = "/ncm/episode"  # once at t=0: config, scene, seed, planner, versions
TOPIC_METRICS = "/ncm/metrics"  # every step
TOPIC_PLAN = "/ncm/plan"  # each planning cycle: frontier nodes and goals, in cells
TOPIC_END = "/ncm/end"  # once: done reason, final metrics, frontiers left

NCM_TOPICS = (TOPIC_EPISODE, TOPIC_METRICS, TOPIC_PLAN, TOPIC_END)

# Cell codes of the map Grid's "state" field (the RGBA fields are for display only).
UNKNOWN, FREE, OCCUPIED, FRONTIER = 0, 1, 2, 3
STATE_NAMES = ("unknown", "free", "occupied", "frontier")
GRID_FIELDS = ("red", "green", "blue", "alpha", "state")  # one uint8 each, in this order

_INT = {"type": "integer"}
_NUM = {"type": "number"}
_STR = {"type": "string"}
_CELLS = {"type": "array", "items": {"type": "array", "items": _INT, "minItems": 2, "maxItems": 2}}
_XY = {"type": "array", "items": {"type": "array", "items": _NUM, "minItems": 2, "maxItems": 2}}

JSON_SCHEMAS: dict[str, tuple[str, dict]] = {
    TOPIC_EPISODE: (
        "ncm.Episode",
        {
            "title": "ncm.Episode",
            "description": "Everything needed to rerun the episode: the composed config, scene, seed, versions.",
            "type": "object",
            "properties": {
                "format": _STR,
                "format_version": _INT,
                "scene": {"type": "object"},
                "scene_spec": {"type": ["string", "null"]},
                "seed": {"type": ["integer", "null"]},
                "planner": _STR,
                "robots": _INT,
                "sim": _STR,
                "time_step_s": _NUM,
                "map": {"type": "object"},
                "robot": {"type": "object"},
                "colors": {"type": "object"},
                "config": {"type": "object"},
                "versions": {"type": "object"},
                "started_at": _STR,
            },
            "required": ["format", "format_version", "scene", "planner", "robots", "time_step_s", "map", "config"],
        },
    ),
    TOPIC_METRICS: (
        "ncm.StepMetrics",
        {
            "title": "ncm.StepMetrics",
            "type": "object",
            "properties": {
                "step": _INT,
                "time_s": _NUM,
                "coverage": _NUM,
                "explored_m2": _NUM,
                "collisions": _INT,
                "bumped": {"type": "array", "items": {"type": "boolean"}},
            },
            "required": ["step", "coverage", "explored_m2", "collisions"],
        },
    ),
    TOPIC_PLAN: (
        "ncm.Plan",
        {
            "title": "ncm.Plan",
            "description": "One planning cycle: reachable frontier nodes and each robot's goal ([-1, -1] = none).",
            "type": "object",
            "properties": {
                "step": _INT,
                "frontier_cells": _INT,
                "frontier_nodes": _CELLS,
                "node_sizes": {"type": "array", "items": _INT},
                "goals": _CELLS,
                "goals_xy": {"type": "array", "items": {"type": ["array", "null"]}},
            },
            "required": ["step", "frontier_nodes", "goals"],
        },
    ),
    TOPIC_END: (
        "ncm.EpisodeEnd",
        {
            "title": "ncm.EpisodeEnd",
            "type": "object",
            "properties": {
                "done_reason": _STR,
                "steps": _INT,
                "coverage": _NUM,
                "result": {"type": "object"},
                "frontiers_left": {
                    "type": "object",
                    "properties": {"cells": _INT, "nodes": _CELLS, "nodes_xy": _XY, "node_sizes": {"type": "array"}},
                },
            },
            "required": ["done_reason", "steps", "coverage", "result", "frontiers_left"],
        },
    ),
}


def json_schema_bytes(topic: str) -> tuple[str, bytes]:
    name, schema = JSON_SCHEMAS[topic]
    return name, json.dumps(schema, separators=(",", ":")).encode()
