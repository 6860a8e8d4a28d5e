"""The Gymnasium env ncm/Exploration-v0: registration, API checks, seeding, overrides, and that
it runs the same loop as ``run_episode``."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ncm_cli  # noqa: F401  (registers the env)
from ncm_cli.config import compose
from ncm_cli.episode import run_episode
from ncm_cli.errors import NcmError
from ncm_cli.planners import make_planner

ENV_ID = "ncm/Exploration-v0"
# A small scene and an 80-step cap: a few planning cycles per episode.
SHORT = ["sim=grid", "scene=procedural:small:0", "episode.max_steps_base=80", "episode.max_steps_per_m2=0"]


def make(*extra: str, **kwargs) -> gym.Env:
    return gym.make(ENV_ID, overrides=[*SHORT, *extra], **kwargs)


def random_episode(env: gym.Env, seed: int) -> tuple[list, list[float], list[dict]]:
    """Masked random actions until the episode ends; the observations, rewards and infos."""
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], [info]
    while True:
        action = env.action_space.sample(mask=tuple(info["action_mask"]))
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        assert obs in env.observation_space
        if terminated or truncated:
            assert terminated == (info["done_reason"] == "complete")
            assert truncated == (info["done_reason"] in ("max_steps", "stuck"))
            return observations, rewards, infos
        assert info["done_reason"] is None


def test_importing_ncm_cli_registers_the_env_without_torch():
    code = "import sys, gymnasium, ncm_cli; print('ncm/Exploration-v0' in gymnasium.registry, 'torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["True", "False"], out.stderr


def test_the_env_passes_gymnasiums_checker_without_warnings():
    env = make()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_random_episodes_score_cycles_with_the_training_reward():
    env = make()
    cfg = env.unwrapped.cfg
    for seed in (0, 1):
        _, rewards, infos = random_episode(env, seed)
        assert len(rewards) >= 2  # an 80-step cap still leaves several planning cycles
        assert infos[-1]["done_reason"] == "max_steps" and infos[-1]["step"] == 80
        steps = [i["step"] for i in infos]
        assert all(b > a for a, b in zip(steps, steps[1:-1]))
        area = env.unwrapped.episode.area_m2
        gained = infos[-1]["coverage"] - infos[0]["coverage"]
        expected = cfg.train.reward_step * infos[-1]["step"] + cfg.train.reward_area * gained * area
        assert sum(rewards) == pytest.approx(expected)
        assert gained > 0
    env.close()


def test_one_seed_gives_one_episode_and_another_seed_another():
    first, second, other = make(), make(), make()
    a_obs, a_rewards, _ = random_episode(first, 7)
    b_obs, b_rewards, _ = random_episode(second, 7)
    assert a_rewards == b_rewards
    for x, y in zip(a_obs, b_obs, strict=True):
        assert all(np.array_equal(x[k], y[k]) for k in x)
    c_obs, _ = other.reset(seed=8)
    assert not np.array_equal(a_obs[0]["poses"], c_obs["poses"])
    # Unseeded resets continue the seeded stream: the same second episode again.
    assert np.array_equal(first.reset()[0]["poses"], second.reset()[0]["poses"])
    for env in (first, second, other):
        env.close()


def test_overrides_reach_the_env():
    env = make("robots=2", "gym.map_size=32", "gym.max_frontiers=8", "planner=greedy", "planner.plan_every=10",
               "episode.replan_when_idle=false", "train.reward_step=-1.0", "train.reward_area=0.0")
    assert env.action_space.shape == (2,) and list(env.action_space.nvec) == [9, 9]
    obs, info = env.reset(seed=0)
    assert obs["map"].shape == (4, 32, 32) and obs["poses"].shape == (2, 3) and obs["distances"].shape == (2, 8)
    assert env.unwrapped.cfg.sim.name == "grid" and info["scene"] == "procedural-small-0"
    _, reward, *_, info = env.step(np.zeros(2, dtype=np.int64))
    assert info["step"] == 10 and reward == -10.0  # greedy with no idle replans: fixed 10-step cycles
    env.close()


def test_a_scene_set_draws_a_scene_per_reset_and_options_pick_one():
    env = make("gym.scenes=procedural:small:0-3")
    drawn = {env.reset(seed=s)[1]["scene"] for s in range(6)}
    assert len(drawn) > 1 and drawn <= {f"procedural-small-{i}" for i in range(4)}
    assert env.reset(seed=0, options={"scene": "procedural:small:5"})[1]["scene"] == "procedural-small-5"
    env.close()


def test_bad_input_raises_one_line_ncm_errors():
    with pytest.raises(NcmError, match="unknown config key"):
        gym.make(ENV_ID, overrides=["episode.no_such_key=1"])
    with pytest.raises(NcmError, match="list of key=value"):
        gym.make(ENV_ID, overrides="sim=grid")
    env = make()
    with pytest.raises(NcmError, match="reset"):
        env.unwrapped.step(np.zeros(3, dtype=np.int64))
    env.reset(seed=0)
    u = env.unwrapped
    for action, message in ((np.zeros(2, dtype=np.int64), "shape"), (np.full(3, u.no_goal + 1), "0-"),
                            (np.full(3, 0.5), "integers"), (np.zeros((3, 1), dtype=np.int64), "shape")):
        with pytest.raises(NcmError, match=message) as caught:
            u.step(action)
        assert "\n" not in str(caught.value)
    with pytest.raises(NcmError, match="reset option"):
        env.reset(options={"scenes": "procedural:small:1"})
    env.close()


def test_a_classical_planner_through_the_env_is_run_episode():
    """The env is the loop of run_episode with the plan coming from outside: CoScan's own plans
    fed back as actions give the same episode, step for step."""
    overrides = ["sim=grid", "scene=procedural:small:0", "planner=coscan"]
    env = gym.make(ENV_ID, overrides=overrides)
    u = env.unwrapped
    expert = make_planner(u.cfg.planner)
    expert.reset(u.n_robots)
    env.reset(seed=0)
    decisions = 0
    while True:
        *_, terminated, truncated, info = env.step(u.action_for(expert.plan(u.context)))
        decisions += 1
        assert info["invalid_goals"] == 0
        if terminated or truncated:
            break
    reference = run_episode(compose(overrides), "procedural:small:0", seed=0)
    assert terminated and reference.done_reason == "complete"
    assert (u.result.steps, u.result.plans, u.result.coverage_curve) == (reference.steps, reference.plans, reference.coverage_curve)
    assert decisions == reference.plans
    env.close()
