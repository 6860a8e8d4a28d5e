"""Large teams: a 100-robot episode on a procedural mp3d-large scene runs, moves and maps, the
compiled large-team kernels agree with their array versions, and ``bench episode --robots``
writes its ``robots_N`` record."""

from __future__ import annotations

import numpy as np
import pytest

from ncm_cli.config import compose, robot_spec, with_values
from ncm_cli.episode import Episode, run_episode

SCENE = "procedural:mp3d-large:9"


def _cfg(planner: str, robots: int, steps: int):
    cfg = compose([f"planner={planner}", "sim=grid", f"robots={robots}", "log.mcap=false"])
    return with_values(cfg, episode={"max_steps_base": steps, "max_steps_per_m2": 0})


def _team_episode(robots: int, steps: int):
    episode = Episode(_cfg("coscan", robots, steps), SCENE, 0)
    episode.run()
    return episode


def _check_team_episode(robots: int, steps: int) -> None:
    episode = _team_episode(robots, steps)
    result = episode.result
    assert result.robots == robots and result.steps == steps
    moved = np.hypot(*(episode.obs.poses[:, :2] - episode.starts[:, :2]).T)
    # The first few dozen steps only the cluster's edge can move: robots deeper inside wait for
    # the ones in front (a 100-robot team: about one in ten by step 30).
    assert (moved > 0.2).sum() >= max(3, robots // 20)
    # Mapping goes on: at least 0.5 % of the 576 m2 (about 3 m2) newly seen. The cluster itself
    # sees 4 % or more at step 0, so the early gain is small.
    curve = np.asarray(result.coverage_curve)
    assert curve[-1] > curve[0] + 0.005 and result.plans >= 1


def test_twenty_robot_episode_moves_and_maps():
    _check_team_episode(20, 20)


@pytest.mark.slow
def test_hundred_robot_episode_moves_and_maps():
    # 20-32 s on a loaded 2-core host (100 robots, 30 steps); the 20-robot one above is the quick check.
    _check_team_episode(100, 30)


def test_compiled_robot_kernels_match_the_arrays():
    """The numba loops that the large teams need give bit-for-bit the array versions' answers."""
    from ncm_cli.mapping.mapper import _on_other_robot_jit
    from ncm_cli.sim.raycast import HeightFieldCamera, _cylinders_jit

    if _on_other_robot_jit is None or _cylinders_jit is None:
        pytest.skip("numba is not installed")
    rng = np.random.default_rng(0)
    n, p = 60, 20000
    poses = np.c_[rng.uniform(0, 8, (n, 2)), rng.uniform(-3, 3, n)]
    ri = rng.integers(0, n, p)
    wx, wy = poses[ri, 0] + rng.normal(0, 0.4, p), poses[ri, 1] + rng.normal(0, 0.4, p)
    r2 = 0.33**2
    dx, dy = wx[:, None] - poses[None, :, 0], wy[:, None] - poses[None, :, 1]
    near = (dx * dx + dy * dy) <= r2
    near[np.arange(p), ri] = False
    got = _on_other_robot_jit(wx, wy, ri, poses[:, 0].copy(), poses[:, 1].copy(), r2)
    assert np.array_equal(got, near.any(axis=1)) and 0 < got.sum() < p

    robot = robot_spec(compose(["sim=grid"]))
    heights = np.zeros((200, 200), np.float32)
    heights[0] = heights[-1] = heights[:, 0] = heights[:, -1] = 2.5
    caster = HeightFieldCamera(heights, (0.0, 0.0), 0.05, robot.camera, robot.radius, robot.height)
    xy, theta = rng.uniform(2, 8, (n, 2)), rng.uniform(-3, 3, n)
    base = caster._march(xy, theta)
    alpha = theta[:, None] + caster.phi[None, :]
    want, fast = base.copy(), base.copy()
    caster._cylinders(want, xy, np.cos(alpha), np.sin(alpha), xy)
    _cylinders_jit(fast, xy, np.cos(alpha), np.sin(alpha), xy, caster.slope, float(robot.camera.mount_height),
                   caster.robot_radius**2, caster.robot_height)
    assert np.array_equal(want, fast) and (want != base).any()


def test_bench_team_record_shape(monkeypatch):
    from ncm_cli.experiments import bench

    calls = []

    def fake_run(cfg, scene, seed):
        calls.append((str(cfg.planner.name), int(cfg.robots), scene, int(cfg.episode.max_steps_base)))
        return run_episode(with_values(cfg, robots=3, episode={"max_steps_base": 3}), "procedural:small:0", seed)

    monkeypatch.setattr("ncm_cli.episode.run_episode", fake_run)
    cfg = compose(["planner=coscan"])
    result = bench.bench_episode_cli(cfg, steps=None, as_json=True, robots=100)
    record = result["robots_100"]
    assert [c[0] for c in calls] == ["coscan", "ncm"]
    assert all(c[1:] == (100, SCENE, int(cfg.bench_team.steps)) for c in calls)
    assert record["robot_steps_per_s"] > 0 and set(record["plan_ms"]) == {"coscan", "ncm"}
    assert record["scene"] == SCENE


def test_crowd_fields_skipped_without_a_march_answer_as_the_march_does(monkeypatch):
    """A packed team (start spacing 0.46 m < the 0.51 m a teammate blocks): the fields proven
    unreachable without a march give every robot the same status and waypoint as marching them."""
    from omegaconf import OmegaConf

    from ncm_cli.local_planner import LocalPlanner
    from ncm_cli.types import GridGeometry, OccupancyMap, RobotSpec

    planner_cfg = OmegaConf.load(__import__("pathlib").Path(__file__).resolve().parents[1] / "conf" / "planner" / "_common.yaml")
    geom = GridGeometry((160, 160), 0.05, (0.0, 0.0))
    walls = np.zeros(geom.shape, bool)
    walls[[0, -1], :] = walls[:, [0, -1]] = True
    walls[80, 0:120] = True  # a wall with a way round on the right
    occ = OccupancyMap(geom, np.ones(geom.shape, bool), walls)
    rr, cc = np.meshgrid(np.arange(5), np.arange(5), indexing="ij")
    cells = np.stack([30 + 9 * rr.ravel(), 30 + 9 * cc.ravel()], axis=1)  # 0.45 m apart
    goal = np.array([130, 40])

    def statuses(planner):
        out = []
        for step in range(3):
            for i, c in enumerate(cells):
                out.append(planner.next_waypoint(occ, i, c, goal, others=np.delete(cells, i, axis=0)))
        return out

    fast = LocalPlanner(geom, RobotSpec(), planner_cfg)
    got = statuses(fast)
    monkeypatch.setattr(LocalPlanner, "_start_may_connect", lambda self, *a: (True, False))
    slow = LocalPlanner(geom, RobotSpec(), planner_cfg)
    want = statuses(slow)
    assert fast.fields_skipped > 0 and fast.fields_computed < slow.fields_computed
    assert [s for _, s in got] == [s for _, s in want]
    assert all(np.array_equal(a, b) for (a, _), (b, _) in zip(got, want))
    assert {s for _, s in got} >= {"ok", "unreachable"}  # the outer ring moves, the inner ones cannot
