"""Read an ncm episode log back, whole or truncated.

The file is read as a stream of records (not through its end-of-file index), so a log whose
writer was killed is read up to its last complete chunk; what stopped the reading is kept in
``EpisodeLog.problem``.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from ncm_cli.errors import NcmError
from ncm_cli.logs import schema as S
from ncm_cli.types import GridGeometry

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass
class GridFrame:
    """One logged map: the cell codes of a crop whose first cell is (r0, c0) of the full map."""

    step: int
    state: np.ndarray  # (h, w) uint8, schema.UNKNOWN / FREE / OCCUPIED / FRONTIER
    r0: int
    c0: int

    def full(self, shape: tuple[int, int]) -> np.ndarray:
        out = np.zeros(shape, dtype=np.uint8)
        h = max(0, min(self.state.shape[0], shape[0] - self.r0))
        w = max(0, min(self.state.shape[1], shape[1] - self.c0))
        out[self.r0:self.r0 + h, self.c0:self.c0 + w] = self.state[:h, :w]
        return out


@dataclass
class EpisodeLog:
    path: Path
    size_bytes: int
    complete: bool  # the file's footer was read: the writer finished it
    readable_bytes: int  # up to the end of the last complete record
    problem: str | None  # why reading stopped early, when it did
    metadata: dict[str, str] | None  # the MCAP Metadata record (written before any chunk)
    episode: dict | None  # /ncm/episode
    metrics: list[dict] = field(default_factory=list)
    plans: list[dict] = field(default_factory=list)
    end: dict | None = None
    pose_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))  # (T, N, 3)
    maps: list[GridFrame] = field(default_factory=list)
    ground_truth: GridFrame | None = None
    ground_truth_geometry: GridGeometry | None = None
    schemas: dict[str, str] = field(default_factory=dict)  # topic -> schema name
    counts: dict[str, int] = field(default_factory=dict)  # topic -> messages read
    log_times: dict[str, list[int]] = field(default_factory=dict)  # topic -> log_time ns of each message

    @property
    def truncated(self) -> bool:
        return not self.complete

    @property
    def time_step_s(self) -> float:
        if self.episode is not None:
            return float(self.episode["time_step_s"])
        if self.metadata and self.metadata.get("time_step_s"):
            return float(self.metadata["time_step_s"])
        return 0.0

    @property
    def geometry(self) -> GridGeometry | None:
        if self.episode is None:
            return None
        m = self.episode["map"]
        return GridGeometry(shape=tuple(m["shape"]), resolution=float(m["resolution"]), origin=tuple(m["origin"]))

    @property
    def last_step(self) -> int:
        """The last step the log has data for."""
        if self.end is not None:
            return int(self.end["steps"])
        candidates = [int(self.metrics[-1]["step"])] if self.metrics else []
        if len(self.pose_steps):
            candidates.append(int(self.pose_steps[-1]))
        return max(candidates) if candidates else 0

    @property
    def scene_name(self) -> str:
        scene = self.info("scene", "?")
        return str(scene.get("name", "?")) if isinstance(scene, dict) else str(scene)

    def info(self, key: str, default=None):
        """A value of the episode metadata, from /ncm/episode or else the MCAP metadata record."""
        if self.episode is not None and key in self.episode:
            return self.episode[key]
        if self.metadata is not None and self.metadata.get(key, "") != "":
            return self.metadata[key]
        return default


def read_log(path: str | Path) -> EpisodeLog:
    """Read an episode log; NcmError (one line) when it is missing, unreadable or not an ncm log."""
    path = Path(path)
    if not path.exists():
        raise NcmError(f"{path}: no such file")
    if path.is_dir():
        raise NcmError(f"{path} is a directory, not an MCAP episode log")
    try:
        handle = open(path, "rb")
    except OSError as exc:
        raise NcmError(f"cannot read {path}: {exc.strerror or exc}") from None
    with handle:
        size = path.stat().st_size
        try:
            magic = handle.read(len(MCAP_MAGIC))
        except OSError as exc:
            raise NcmError(f"cannot read {path}: {exc.strerror or exc}") from None
        if magic != MCAP_MAGIC:
            raise NcmError(f"{path} is not an MCAP file" + (" (it is empty)" if size == 0 else ""))
        handle.seek(0)
        return _read_records(path, handle, size)


def _read_records(path: Path, handle, size: int) -> EpisodeLog:
    log = EpisodeLog(path=path, size_bytes=size, complete=False, readable_bytes=0, problem=None, metadata=None, episode=None)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    # A record longer than the whole file can only come from a cut or damaged file.
    records = StreamReader(handle, validate_crcs=True, record_size_limit=max(size, 1)).records
    tf_steps: list[int] = []
    tf_poses: list[np.ndarray] = []
    grids: list[tuple[int, Grid]] = []
    while True:
        try:
            record = next(records)
        except StopIteration:
            break
        except Exception as exc:  # noqa: BLE001 - any parse failure past the magic means a cut or damaged file
            log.problem = _describe_stop(exc, handle, size)
            break
        if isinstance(record, Footer):
            log.complete = True
        elif isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
            schema = schemas.get(record.schema_id)
            log.schemas[record.topic] = schema.name if schema is not None else ""
        elif isinstance(record, Metadata) and record.name == S.METADATA_NAME:
            log.metadata = dict(record.metadata)
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None:
                continue
            _take_message(log, channel, record, tf_steps, tf_poses, grids)
        log.readable_bytes = _position(handle, log.readable_bytes)
    if log.complete:
        log.readable_bytes = size

    if not log.schemas and log.metadata is None:
        if log.problem is not None:
            raise NcmError(f"{path}: truncated or damaged before any ncm episode data ({log.problem})")
        raise NcmError(f"{path} is an MCAP file without ncm episode channels; not an ncm episode log")
    if log.metadata is None and not any(topic in log.schemas for topic in S.NCM_TOPICS):
        raise NcmError(
            f"{path} is an MCAP file without ncm episode channels ({', '.join(S.NCM_TOPICS[:2])}); "
            "not an ncm episode log"
        )

    dt = log.time_step_s
    if tf_poses:
        n = max(len(p) for p in tf_poses)
        log.poses = np.stack([np.pad(p, ((0, n - len(p)), (0, 0)), constant_values=np.nan) for p in tf_poses])
        times = np.asarray(tf_steps, dtype=np.float64)
        log.pose_steps = np.rint(times / (dt * 1e9)).astype(np.int64) if dt > 0 else np.zeros(len(times), np.int64)
    if log.end is None and log.metrics:
        # A chunk may end inside a step: keep whole steps, the last one that has its metrics.
        keep = log.pose_steps <= int(log.metrics[-1]["step"])
        log.pose_steps, log.poses = log.pose_steps[keep], log.poses[keep]
    geometry = log.geometry
    for ns, grid in grids:
        frame = _grid_frame(grid, geometry, _step_of(ns, dt))
        if frame is not None:
            log.maps.append(frame)
    return log


def _take_message(log: EpisodeLog, channel: Channel, message: Message, tf_steps, tf_poses, grids) -> None:
    topic = channel.topic
    log.counts[topic] = log.counts.get(topic, 0) + 1
    log.log_times.setdefault(topic, []).append(int(message.log_time))
    if channel.message_encoding == "json" and topic in S.NCM_TOPICS:
        try:
            payload = json.loads(message.data)
        except ValueError:
            return
        if topic == S.TOPIC_EPISODE:
            log.episode = payload
        elif topic == S.TOPIC_METRICS:
            log.metrics.append(payload)
        elif topic == S.TOPIC_PLAN:
            log.plans.append(payload)
        elif topic == S.TOPIC_END:
            log.end = payload
        return
    if channel.message_encoding != "protobuf":
        return
    schema_name = log.schemas.get(topic)
    if topic == S.TOPIC_TF and schema_name == "foxglove.FrameTransforms":
        msg = FrameTransforms.FromString(message.data)
        poses = {}
        for tf in msg.transforms:
            if tf.parent_frame_id != S.MAP_FRAME or not tf.child_frame_id.startswith("robot_"):
                continue
            q = tf.rotation
            theta = 2.0 * np.arctan2(q.z, q.w)
            poses[int(tf.child_frame_id.split("_", 1)[1])] = (tf.translation.x, tf.translation.y, theta)
        if poses:
            arr = np.full((max(poses) + 1, 3), np.nan)
            for i, p in poses.items():
                arr[i] = p
            tf_poses.append(arr)
            tf_steps.append(int(message.log_time))  # to steps once the time step is known (end of reading)
    elif topic == S.TOPIC_MAP and schema_name == "foxglove.Grid":
        grids.append((int(message.log_time), Grid.FromString(message.data)))
    elif topic == S.TOPIC_GROUND_TRUTH and schema_name == "foxglove.Grid":
        grid = Grid.FromString(message.data)
        frame = _grid_state(grid)
        if frame is not None:
            res = float(grid.cell_size.x)
            log.ground_truth = GridFrame(step=0, state=frame, r0=0, c0=0)
            log.ground_truth_geometry = GridGeometry(
                shape=frame.shape, resolution=res, origin=(grid.pose.position.x, grid.pose.position.y)
            )


def _step_of(ns: int, dt: float) -> int:
    return int(round(ns / (dt * 1e9))) if dt > 0 else 0


def _grid_state(grid: Grid) -> np.ndarray | None:
    offset = next((f.offset for f in grid.fields if f.name == "state"), None)
    if offset is None or grid.column_count == 0 or grid.row_stride == 0:
        return None
    data = np.frombuffer(grid.data, dtype=np.uint8)
    rows = len(data) // grid.row_stride
    table = data[: rows * grid.row_stride].reshape(rows, grid.row_stride)
    return np.ascontiguousarray(table[:, offset::grid.cell_stride][:, : grid.column_count])


def _grid_frame(grid: Grid, geometry: GridGeometry | None, step: int) -> GridFrame | None:
    state = _grid_state(grid)
    if state is None or geometry is None:
        return None
    res = geometry.resolution
    c0 = int(round((grid.pose.position.x - geometry.origin[0]) / res))
    r0 = int(round((grid.pose.position.y - geometry.origin[1]) / res))
    return GridFrame(step=step, state=state, r0=r0, c0=c0)


def _position(handle, fallback: int) -> int:
    try:
        return int(handle.tell())
    except (OSError, ValueError):
        return fallback


def _describe_stop(exc: Exception, handle, size: int) -> str:
    at = _position(handle, 0)
    kind = "cut short" if at >= size or isinstance(exc, struct.error) or type(exc).__name__ in (
        "EndOfFile", "RecordLengthLimitExceeded") else "damaged"
    return f"file {kind} at byte {at} of {size} ({type(exc).__name__})"

