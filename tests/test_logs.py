"""Episode logs (MCAP, Foxglove schemas) and `ncm replay`.

Most tests drive ``McapEpisodeLogger`` with a synthetic episode (hand-made scene, a map that
grows around robots moving on fixed paths, frontiers and goals), so they do not depend on the
other stages; the end-to-end tests run the real loop.
"""

from __future__ import annotations

import json
import os
import re
import signal
import struct
import subprocess
import sys
import textwrap
from dataclasses import asdict, dataclass, field
from io import StringIO
from pathlib import Path

import numpy as np
import pytest
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from rich.console import Console

from ncm_cli.config import compose
from ncm_cli.errors import NcmError
from ncm_cli.logs import McapEpisodeLogger, episode_log_path, read_log, replay_cli
from ncm_cli.logs import schema as S
from ncm_cli.logs.replay import sparkline
from ncm_cli.logs.writer import grid_state
from ncm_cli.types import FREE, WALL, Assignment, FrontierSet, GridGeometry, Observation, OccupancyMap, Scene

REPO = Path(__file__).resolve().parents[1]
LAB_IPA = REPO.parent / "shared" / "scenes" / "ipa" / "lab_ipa.yaml"


class JsonDecoderFactory(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


DECODERS = [DecoderFactory(), JsonDecoderFactory()]


def make_cfg(*overrides: str):
    if "log" in compose(["sim=grid"]):
        return compose(["sim=grid", *overrides])
    return compose(["sim=grid", "+log=default", *overrides])  # until conf/config.yaml lists the log group


@dataclass
class Result:
    """The fields of EpisodeResult that a log records (the logger only calls .row())."""

    scene: str
    planner: str
    robots: int
    seed: int
    steps: int
    coverage: float
    done_reason: str
    collisions: int
    explored_m2: float
    coverage_curve: list = field(default_factory=list, repr=False)

    def row(self) -> dict:
        out = asdict(self)
        out.pop("coverage_curve")
        return out


def synthetic_scene(width_m: float = 15.0, height_m: float = 10.0, res: float = 0.05) -> Scene:
    h, w = int(round(height_m / res)), int(round(width_m / res))
    occ = np.full((h, w), FREE, dtype=np.uint8)
    occ[:3, :] = occ[-3:, :] = WALL
    occ[:, :3] = occ[:, -3:] = WALL
    occ[:, w // 2: w // 2 + 3] = WALL
    occ[h // 3: h // 3 + int(1.0 / res), w // 2: w // 2 + 3] = FREE  # a door
    heights = np.where(occ == WALL, 2.5, 0.0).astype(np.float32)
    return Scene(
        name="synthetic", occupancy=occ, heights=heights,
        geometry=GridGeometry(shape=(h, w), resolution=res, origin=(-1.0, -2.0)),
        wall_height=2.5, source="test:synthetic",
    )


def run_synthetic(logger, cfg, *, steps: int = 120, n: int = 3, plan_every: int = 25, seed: int = 0,
                  scene: Scene | None = None, done_reason: str = "max_steps", depth: bool = False,
                  kill_at: int | None = None) -> tuple[Result, dict]:
    """Drive ``logger`` through an episode shaped like run_episode's; returns the result and truth."""
    rng = np.random.default_rng(seed)
    scene = scene or synthetic_scene()
    cell = float(cfg.mapping.cell_m)
    width_m, height_m = scene.geometry.extent
    geometry = GridGeometry(shape=(int(np.ceil(height_m / cell)), int(np.ceil(width_m / cell))),
                            resolution=cell, origin=scene.geometry.origin)
    h, w = geometry.shape
    rows, cols = np.mgrid[0:h, 0:w]
    walls = np.zeros(geometry.shape, bool)
    wr, wc = np.nonzero(scene.occupancy == WALL)
    wall_cells = geometry.world_to_cell(scene.geometry.cell_to_world(np.stack([wr, wc], 1)))
    walls[wall_cells[:, 0], wall_cells[:, 1]] = True
    ox, oy = geometry.origin
    start = np.array([ox + 2.0, oy + 2.0])
    angles = np.linspace(0.2, 1.3, n)
    speed = 0.065
    explored = np.zeros(geometry.shape, bool)

    def poses_at(k: int) -> np.ndarray:
        dist = np.minimum(k * speed, min(width_m, height_m) - 4.0)
        xy = start + dist * np.stack([np.cos(angles), np.sin(angles)], 1) + 0.3 * np.arange(n)[:, None]
        return np.column_stack([xy, angles + 0.1 * np.sin(k / 7.0)])

    def sense(poses: np.ndarray) -> OccupancyMap:
        for p in poses:
            c = geometry.world_to_cell(p[:2])
            d2 = (rows - c[0]) ** 2 + (cols - c[1]) ** 2
            ragged = rng.random(geometry.shape) < 0.85
            explored[(d2 <= (2.0 / cell) ** 2) & ragged] = True
        return OccupancyMap(geometry, explored.copy(), explored & walls)

    def frontiers_of(occ: OccupancyMap) -> FrontierSet:
        open_ = occ.open
        unknown = ~occ.explored
        near = np.zeros_like(unknown)
        near[1:] |= unknown[:-1]
        near[:-1] |= unknown[1:]
        near[:, 1:] |= unknown[:, :-1]
        near[:, :-1] |= unknown[:, 1:]
        cells = np.argwhere(open_ & near).astype(np.int64)
        nodes = cells[::40]
        return FrontierSet(cells, nodes, np.full(len(nodes), 40, np.int64))

    truth = {"poses": [], "coverage": [], "plans": []}
    depth_shape = (n, 8, 12)
    p0 = poses_at(0)
    obs = Observation(0, p0, rng.random(depth_shape).astype(np.float32) if depth else None, np.zeros(n, bool))
    occ = sense(p0)
    logger.on_reset(scene, cfg, obs, occ)
    truth["poses"].append(p0)
    collisions = 0
    frontiers = frontiers_of(occ)
    goals = np.full((n, 2), -1, np.int64)
    for k in range(steps + 1):
        if k % plan_every == 0:
            frontiers = frontiers_of(occ)
            goals = np.full((n, 2), -1, np.int64)
            if len(frontiers.nodes):
                pick = rng.integers(0, len(frontiers.nodes), size=n)
                goals = frontiers.nodes[pick].copy()
                goals[-1] = -1  # the last robot has no goal
            logger.on_plan(k, frontiers, Assignment(goals))
            truth["plans"].append(k)
        if k == steps:
            break
        if getattr(logger, "wants_paths", False):
            here = geometry.world_to_cell(poses_at(k)[:, :2])
            ends = np.where(goals[:, :1] >= 0, goals, here)
            logger.on_paths(k, [np.linspace(a, b, 10).round().astype(np.int64) for a, b in zip(here, ends)])
        p = poses_at(k + 1)
        bumped = rng.random(n) < 0.05
        collisions += int(bumped.sum())
        obs = Observation(k + 1, p, rng.random(depth_shape).astype(np.float32) if depth else None, bumped)
        occ = sense(p)
        coverage = float(occ.open.sum()) / float((~walls).sum())
        waypoints = p[:, :2] + 0.2
        waypoints[-1] = np.nan
        logger.on_step(k + 1, obs, occ, waypoints, {"coverage": coverage, "collisions": collisions})
        truth["poses"].append(p)
        truth["coverage"].append(coverage)
        if kill_at is not None and k + 1 == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)
    result = Result(scene.name, str(cfg.planner.name), n, seed, steps, round(truth["coverage"][-1], 5), done_reason,
                    collisions, round(float(occ.open.sum()) * cell**2, 2), truth["coverage"])
    truth["occ"] = occ
    truth["frontiers"] = frontiers
    logger.on_end(result, occ, frontiers)
    return result, truth


def write_log(path: Path, *overrides: str, **kwargs):
    cfg = make_cfg(*overrides)
    logger = McapEpisodeLogger(path, cfg, seed=kwargs.get("seed", 0), scene_spec="test:synthetic")
    result, truth = run_synthetic(logger, cfg, **kwargs)
    return cfg, result, truth


def replay_text(path: Path, **kwargs) -> str:
    out = StringIO()
    console = Console(file=out, width=160, force_terminal=False, color_system=None)
    replay_cli(Path(path), kwargs.get("video"), kwargs.get("png"), kwargs.get("step"), console)
    return out.getvalue()


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "episode.mcap"
    cfg, result, truth = write_log(path, steps=120, plan_every=25)
    return path, cfg, result, truth


# -- the file, read with the mcap reader and the protobuf decoders ---------------------------

def test_channels_use_foxglove_schemas_and_json_schemas(logged):
    path, cfg, result, truth = logged
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=DECODERS)
        summary = reader.get_summary()
        schemas = {s.id: s for s in summary.schemas.values()}
        by_topic = {c.topic: (c, schemas[c.schema_id]) for c in summary.channels.values()}
        counts = {c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()}
    expected = {
        S.TOPIC_MAP: "foxglove.Grid", S.TOPIC_GROUND_TRUTH: "foxglove.Grid", S.TOPIC_TF: "foxglove.FrameTransforms",
        S.TOPIC_ROBOTS: "foxglove.SceneUpdate", S.TOPIC_FRONTIERS: "foxglove.SceneUpdate",
        S.TOPIC_GOALS: "foxglove.SceneUpdate", S.TOPIC_TRAJECTORIES: "foxglove.SceneUpdate",
        **{S.topic_path(i): "foxglove.PosesInFrame" for i in range(3)},
    }
    for topic, name in expected.items():
        channel, schema = by_topic[topic]
        assert schema.name == name and schema.encoding == "protobuf" and channel.message_encoding == "protobuf", topic
    for topic in S.NCM_TOPICS:
        channel, schema = by_topic[topic]
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema", topic
        assert json.loads(schema.data)["type"] == "object"
    assert not any(t.endswith("/depth") for t in by_topic)  # depth is off by default

    steps, plans = result.steps, len(truth["plans"])
    assert counts[S.TOPIC_TF] == steps + 1
    assert counts[S.TOPIC_METRICS] == steps
    assert all(counts[S.topic_path(i)] == steps for i in range(3))
    assert counts[S.TOPIC_MAP] == counts[S.TOPIC_TRAJECTORIES] == plans + 1  # each planning cycle, the end
    assert counts[S.TOPIC_PLAN] == plans
    assert counts[S.TOPIC_FRONTIERS] == plans + 1
    assert counts[S.TOPIC_GOALS] == plans
    assert counts[S.TOPIC_EPISODE] == counts[S.TOPIC_END] == counts[S.TOPIC_ROBOTS] == 1
    assert summary.statistics.message_end_time == int(round(steps * cfg.sim.time_step_s * 1e9))


def test_timestamps_are_simulation_time_and_payloads_round_trip(logged):
    path, cfg, result, truth = logged
    dt_ns = cfg.sim.time_step_s * 1e9
    tf_times, tf_poses, grid_times, metrics = [], [], [], []
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=DECODERS)
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic == S.TOPIC_TF:
                tf_times.append(message.log_time)
                stamp = decoded.transforms[0].timestamp
                assert stamp.seconds * 10**9 + stamp.nanos == message.log_time
                assert [t.parent_frame_id for t in decoded.transforms] == ["map"] * 3
                assert [t.child_frame_id for t in decoded.transforms] == ["robot_0", "robot_1", "robot_2"]
                tf_poses.append([(t.translation.x, t.translation.y, 2 * np.arctan2(t.rotation.z, t.rotation.w))
                                 for t in decoded.transforms])
            elif channel.topic == S.TOPIC_MAP:
                grid_times.append(message.log_time)
                assert decoded.frame_id == "map"
                assert decoded.timestamp.seconds * 10**9 + decoded.timestamp.nanos == message.log_time
                assert [f.name for f in decoded.fields] == ["red", "green", "blue", "alpha", "state"]
                assert decoded.cell_size.x == pytest.approx(cfg.mapping.cell_m)
                assert len(decoded.data) == decoded.row_stride * (len(decoded.data) // decoded.row_stride)
            elif channel.topic == S.TOPIC_METRICS:
                metrics.append(decoded)
            elif channel.topic == S.topic_path(0):
                assert decoded.frame_id == "map" and len(decoded.poses) == 3  # robot -> waypoint -> goal
            elif channel.topic == S.topic_path(2):
                assert len(decoded.poses) == 1  # no waypoint: only the robot
            elif channel.topic == S.TOPIC_ROBOTS:
                cylinder = decoded.entities[0].cylinders[0]
                assert decoded.entities[0].frame_id == "robot_0"
                assert cylinder.size.x == pytest.approx(2 * cfg.robot.radius)
                assert cylinder.size.z == pytest.approx(cfg.robot.height)
    assert tf_times == [int(round(k * dt_ns)) for k in range(result.steps + 1)]
    np.testing.assert_allclose(np.asarray(tf_poses), np.asarray(truth["poses"]), atol=1e-9)
    assert grid_times == sorted(grid_times)
    assert [int(round(t / dt_ns)) for t in grid_times] == [*truth["plans"], result.steps]
    assert [m["step"] for m in metrics] == list(range(1, result.steps + 1))
    assert [m["coverage"] for m in metrics] == truth["coverage"]


def test_read_log_gives_back_maps_poses_and_end(logged):
    path, cfg, result, truth = logged
    log = read_log(path)
    assert log.complete and log.problem is None and log.end is not None
    assert log.end["steps"] == result.steps and log.end["coverage"] == result.coverage
    assert log.episode["seed"] == 0 and log.episode["planner"] == cfg.planner.name
    assert log.episode["config"]["sim"]["name"] == "grid" and "numpy" in log.episode["versions"]
    np.testing.assert_array_equal(log.pose_steps, np.arange(result.steps + 1))
    final = log.maps[-1]
    occ, frontiers = truth["occ"], truth["frontiers"]
    np.testing.assert_array_equal(final.full(occ.geometry.shape), grid_state(occ, frontiers.cells))
    assert log.maps[0].state.size < occ.explored.size / 4  # cropped to the explored box (at the start)
    assert log.end["frontiers_left"]["cells"] == len(frontiers.cells)
    assert log.ground_truth is not None and log.ground_truth.state.shape == (200, 300)


def test_map_interval_and_depth_images(tmp_path):
    path = tmp_path / "depth.mcap"
    cfg, result, truth = write_log(path, "log.map_every_steps=10", "log.depth=true", steps=60, plan_every=25, depth=True)
    log = read_log(path)
    map_steps = [m.step for m in log.maps]
    # every 10 steps; the planning cycles at 25 and 50 come too soon after one (map_min_interval_steps)
    assert map_steps == [0, 10, 20, 30, 40, 50, 60, 60]
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=DECODERS)
        images = [(c.topic, d) for _, c, _, d in reader.iter_decoded_messages(topics=[S.topic_depth(1)])]
    assert len(images) == result.steps + 1
    image = images[0][1]
    assert image.encoding == "32FC1" and (image.height, image.width) == (8, 12) and image.step == 48
    assert np.frombuffer(image.data, dtype="<f4").shape == (96,)


def test_replanning_every_step_sends_the_map_at_most_every_min_interval(tmp_path):
    path = tmp_path / "replans.mcap"
    write_log(path, "log.map_min_interval_steps=10", steps=100, plan_every=1)
    log = read_log(path)
    assert len(log.plans) == 101
    assert [m.step for m in log.maps] == [*range(0, 101, 10), 100]  # the end always sends one
    assert log.counts[S.TOPIC_TRAJECTORIES] == len(log.maps)


def test_full_planned_paths_through_the_on_paths_hook(tmp_path):
    path = tmp_path / "paths.mcap"
    write_log(path, "log.full_paths=true", "log.path_stride_cells=3", steps=30)
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=DECODERS)
        lengths = {i: [len(d.poses) for _, _, _, d in reader.iter_decoded_messages(topics=[S.topic_path(i)])]
                   for i in (0,)}
    assert lengths[0] == [4] * 30  # robot, path cells 3, 6 and 9 (the goal)


# -- replay -----------------------------------------------------------------------------------

def test_sparkline():
    assert sparkline([0.0, 0.5, 1.0]) == "▁▅█"
    assert len(sparkline(np.linspace(0, 1, 1000), width=60)) == 60
    assert sparkline([]) == ""


def test_replay_summary_matches_the_episode(logged):
    path, cfg, result, truth = logged
    text = replay_text(path)
    assert "synthetic" in text and cfg.planner.name in text
    assert re.search(rf"^steps +{result.steps} *$", text, re.M)
    assert f"{result.coverage:.1%}" in text
    assert "max_steps" in text and "step cap was reached at step 120" in text
    assert "frontiers left" in text and "truncated" not in text
    assert any(block in text for block in "▁▂▃▄▅▆▇█")
    for label in ("scene", "steps", "coverage", "done", "why it ended", "frontiers left", "plans / maps"):
        assert len(re.findall(rf"^{re.escape(label)}  ", text, re.M)) == 1, (label, text)


def test_a_log_with_no_step_says_so_plainly(tmp_path):
    path = tmp_path / "full.mcap"
    write_log(path, "log.chunk_size_kb=8", steps=200, plan_every=20)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:300])
    text = replay_text(cut)
    assert re.search(r"^steps +0 +\(no step was logged\)", text, re.M), text
    assert "from the no step" not in text


def test_truncated_logs_replay_up_to_the_last_complete_chunk(tmp_path):
    path = tmp_path / "full.mcap"
    cfg, result, truth = write_log(path, "log.chunk_size_kb=8", steps=200, plan_every=20)
    data = path.read_bytes()
    full = read_log(path)
    assert full.complete
    summary_start = struct.unpack("<Q", data[-8 - 29 + 9: -8 - 29 + 17])[0]  # footer: opcode, length, offsets
    last_steps = []
    for fraction in (0.05, 0.3, 0.6, 0.9, 0.999):
        cut = tmp_path / f"cut_{fraction}.mcap"
        cut.write_bytes(data[: int(summary_start * fraction)])
        log = read_log(cut)
        assert log.truncated and log.problem and log.end is None
        steps = [m["step"] for m in log.metrics]
        assert steps == list(range(1, len(steps) + 1))  # a prefix of the episode, nothing lost inside
        assert [m["coverage"] for m in log.metrics] == truth["coverage"][: len(steps)]
        if steps:
            np.testing.assert_array_equal(log.pose_steps, np.arange(len(steps) + 1))
        text = replay_text(cut)
        assert "truncated" in text
        if steps:
            assert "last metrics message" in text and re.search(rf"^steps +{steps[-1]} ", text, re.M)
        last_steps.append(len(steps))
    assert last_steps == sorted(last_steps) and last_steps[-1] > 150
    in_summary = tmp_path / "cut_summary.mcap"  # the episode is all there, only the index is lost
    in_summary.write_bytes(data[: summary_start + 100])
    log = read_log(in_summary)
    assert log.truncated and log.end is not None and log.end["steps"] == result.steps
    assert "truncated" in replay_text(in_summary)
    header_only = tmp_path / "header.mcap"
    header_only.write_bytes(data[:12])
    with pytest.raises(NcmError, match="truncated or damaged before any ncm episode data"):
        read_log(header_only)


def test_a_killed_writer_leaves_a_readable_file(tmp_path):
    """SIGKILL mid-episode: every chunk the writer emitted is on disk."""
    path = tmp_path / "killed.mcap"
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from pathlib import Path
        from test_logs import McapEpisodeLogger, make_cfg, run_synthetic
        cfg = make_cfg("log.chunk_size_kb=16")
        run_synthetic(McapEpisodeLogger(Path({str(path)!r}), cfg), cfg, steps=400, kill_at=300)
    """)
    proc = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    log = read_log(path)
    assert log.truncated and log.end is None
    assert 150 < len(log.metrics) < 300
    text = replay_text(path, png=tmp_path / "killed.png")
    assert "truncated" in text and (tmp_path / "killed.png").stat().st_size > 0


def test_a_log_closed_without_an_end_is_reported(tmp_path):
    path = tmp_path / "raised.mcap"
    cfg = make_cfg()
    logger = McapEpisodeLogger(path, cfg)

    class Boom(Exception):
        pass

    class Stop:
        def __getattr__(self, name):
            return getattr(logger, name)

        def on_step(self, step, *args):
            logger.on_step(step, *args)
            if step == 30:
                raise Boom

    with pytest.raises(Boom):
        with logger:
            run_synthetic(Stop(), cfg, steps=100)
    log = read_log(path)
    assert log.complete and log.end is None and len(log.metrics) == 30
    assert "incomplete" in replay_text(path)


def test_bad_input_is_one_line_ncm_error(tmp_path):
    from mcap.writer import Writer

    text = tmp_path / "notes.mcap"
    text.write_text("hello, not an mcap\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as handle:
        writer = Writer(handle)
        writer.start()
        schema = writer.register_schema("x", "jsonschema", b"{}")
        channel = writer.register_channel("/other", "json", schema)
        writer.add_message(channel, 0, b"{}", 0)
        writer.finish()
    cases = {
        tmp_path / "missing.mcap": "no such file",
        tmp_path: "is a directory",
        text: "is not an MCAP file",
        empty: "is not an MCAP file",
        foreign: "without ncm episode channels",
    }
    for path, message in cases.items():
        with pytest.raises(NcmError, match=message) as info:
            replay_text(path)
        assert "\n" not in str(info.value)
    logged_path = tmp_path / "ok.mcap"
    write_log(logged_path, steps=20)
    for kwargs, message in (
        ({"step": 3}, "--step picks the frame of --png"),
        ({"png": tmp_path / "x.jpg"}, "--png must end in .png"),
        ({"video": tmp_path / "x.avi"}, "--video must end in .mp4 or .gif"),
        ({"png": tmp_path / "x.png", "step": 21}, "outside the logged steps 0..20"),
    ):
        with pytest.raises(NcmError, match=message):
            replay_text(logged_path, **kwargs)


def test_png_frames_and_trajectory_figure(logged, tmp_path):
    from PIL import Image

    path, cfg, result, truth = logged
    final, middle = tmp_path / "final.png", tmp_path / "step60.png"
    assert "trajectory figure, step 120" in replay_text(path, png=final)
    assert "frame, step 60" in replay_text(path, png=middle, step=60)
    for png in (final, middle):
        image = np.asarray(Image.open(png).convert("RGB"))
        assert image.shape[0] > 200 and image.shape[1] > 200
        assert len(np.unique(image.reshape(-1, 3), axis=0)) > 8  # a picture, not a blank canvas
    assert not np.array_equal(np.asarray(Image.open(final)), np.asarray(Image.open(middle)))


def test_video_gif_and_mp4(tmp_path):
    import imageio.v2 as imageio
    import imageio.v3 as iio

    path = tmp_path / "short.mcap"
    write_log(path, steps=40, plan_every=10)
    gif, mp4 = tmp_path / "run.gif", tmp_path / "run.mp4"
    assert "wrote" in replay_text(path, video=gif)
    frames = iio.imread(gif, index=None)
    assert frames.shape[0] == 9  # steps 0, 5, ..., 40 at the default 5 steps per frame
    replay_text(path, video=mp4)
    reader = imageio.get_reader(mp4, format="FFMPEG")
    try:
        assert reader.count_frames() == 9
        assert reader.get_data(0).shape[0] % 16 == 0
    finally:
        reader.close()


def test_episode_log_path_names_one_file_per_job(tmp_path):
    assert episode_log_path(tmp_path, "procedural:middle:0", "coscan", 3) == tmp_path / "episodes" / "procedural-middle-0_coscan_s3.mcap"
    assert episode_log_path(tmp_path, str(LAB_IPA), "greedy", 0).name == "lab_ipa_greedy_s0.mcap"


def test_a_long_synthetic_episode_stays_small(tmp_path):
    """1,000 steps, 3 robots, a 40 m x 30 m scene, a planning cycle every 10 steps (pessimistic)."""
    path = tmp_path / "long.mcap"
    write_log(path, steps=1000, plan_every=10, scene=synthetic_scene(40.0, 30.0))
    size = path.stat().st_size
    print(f"synthetic 1000-step 3-robot log: {size / 1e6:.2f} MB")
    assert size < 5e6


# -- end to end: the real episode loop --------------------------------------------------------

CLOCK_COLUMNS = {"wall_s", "loop_s", "plan_ms_mean", "plan_ms_p95"}


@pytest.fixture(scope="module")
def real_episode(tmp_path_factory):
    from ncm_cli.logs import run_logged_episode

    # small chunks, so that cutting the file loses whole chunks, the episode's end among them
    cfg = make_cfg("episode.max_steps_base=400", "episode.max_steps_per_m2=0", "log.chunk_size_kb=8")
    path = episode_log_path(tmp_path_factory.mktemp("run"), "procedural:small:0", str(cfg.planner.name), 0)
    result = run_logged_episode(cfg, "procedural:small:0", 0, path)
    return cfg, path, result


def test_a_real_episode_log_matches_its_result(real_episode):
    from ncm_cli.episode import run_episode

    cfg, path, result = real_episode
    log = read_log(path)
    assert log.complete and log.end is not None
    row = {k: v for k, v in result.row().items() if k not in CLOCK_COLUMNS}
    assert {k: v for k, v in log.end["result"].items() if k not in CLOCK_COLUMNS} == row
    assert log.end["steps"] == result.steps and log.end["coverage"] == result.coverage
    assert [m["step"] for m in log.metrics] == list(range(1, result.steps + 1))
    assert [m["coverage"] for m in log.metrics] == result.coverage_curve
    assert log.metrics[-1]["collisions"] == result.collisions
    assert log.metrics[-1]["explored_m2"] == pytest.approx(result.explored_m2, abs=0.01)
    np.testing.assert_array_equal(log.pose_steps, np.arange(result.steps + 1))
    assert len(log.plans) == result.plans
    assert log.counts[S.TOPIC_TF] == result.steps + 1
    assert log.episode["seed"] == 0 and log.episode["scene_spec"] == "procedural:small:0"
    assert log.episode["robots"] == cfg.robots == log.poses.shape[1]
    dt_ns = cfg.sim.time_step_s * 1e9
    assert log.log_times[S.TOPIC_END] == [int(round(result.steps * dt_ns))]
    assert all(t == int(round(p["step"] * dt_ns)) for t, p in zip(log.log_times[S.TOPIC_PLAN], log.plans))
    # logging does not change the episode
    plain = run_episode(cfg, "procedural:small:0", 0)
    assert {k: v for k, v in plain.row().items() if k not in CLOCK_COLUMNS} == row

    text = replay_text(path)
    assert re.search(rf"^steps +{result.steps} *$", text, re.M)
    assert f"({result.coverage})" in text and result.done_reason in text


def test_a_real_episode_cut_short_replays_and_renders(real_episode, tmp_path):
    cfg, path, result = real_episode
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    log = read_log(cut)
    assert log.truncated and log.end is None and 0 < len(log.metrics) < result.steps
    last = log.metrics[-1]
    assert last["coverage"] == result.coverage_curve[last["step"] - 1]
    png = tmp_path / "cut.png"
    text = replay_text(cut, png=png)
    assert "truncated" in text and "last metrics message" in text and png.stat().st_size > 0


def test_an_episode_stopped_by_the_step_cap_lists_the_frontiers_left(tmp_path):
    from ncm_cli.logs import run_logged_episode

    cfg = make_cfg("episode.max_steps_base=60", "episode.max_steps_per_m2=0")
    path = tmp_path / "capped.mcap"
    result = run_logged_episode(cfg, "procedural:small:0", 0, path)
    assert result.done_reason == "max_steps"
    log = read_log(path)
    left = log.end["frontiers_left"]
    assert left["cells"] > 0 and len(left["nodes"]) == len(left["nodes_xy"]) > 0
    text = replay_text(path, png=tmp_path / "capped.png")
    assert "step cap was reached at step 60" in text and "frontiers left" in text


@pytest.mark.skipif(not LAB_IPA.is_file(), reason="needs the shared lab_ipa map")
def test_a_1000_step_3_robot_episode_log_is_under_5_mb(tmp_path):
    from ncm_cli.logs import run_logged_episode

    cfg = make_cfg("robots=3", "episode.max_steps_base=1000", "episode.max_steps_per_m2=0")
    path = tmp_path / "lab.mcap"
    result = run_logged_episode(cfg, str(LAB_IPA), 0, path)
    size = path.stat().st_size
    print(f"lab_ipa {result.steps} steps, {result.plans} plans: {size / 1e6:.2f} MB")
    assert result.steps >= 900 and size < 5e6
