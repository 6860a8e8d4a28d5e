"""PPO training of the learned planner: GAE, rewards, the update, checkpoints and tiny runs."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from _procs import kill_a_worker, needs_proc, start_ncm, stderr_after_a_worker_died

from ncm_cli.config import compose
from ncm_cli.errors import NcmError
from ncm_cli.ncm.graph import GraphInput
from ncm_cli.ncm.planner import actor_from_cfg
from ncm_cli.train.checkpoint import read_checkpoint, restore, save_checkpoint
from ncm_cli.train.critic import CHANNELS, SCALARS, Critic, critic_obs
from ncm_cli.train.ppo import (
    PPOSettings,
    RolloutBatch,
    chunks,
    clipped_objective,
    cycle_discounts,
    decision_weights,
    gae,
    ppo_losses,
    ppo_update,
)
from ncm_cli.ncm.io import model_payload
from ncm_cli.train.rollout import EpisodeRollout, cycle_rewards, rollout_episode, weights_as_bytes
from ncm_cli.train.trainer import Trainer, check_training_scenes, train_cli, train_overrides
from ncm_cli.experiments import runio
from ncm_cli.types import GridGeometry, OccupancyMap

REPO = Path(__file__).resolve().parents[1]
SHARED_SCENES = REPO.parent / "shared" / "scenes"

TINY = [
    "scene=procedural:small:0",
    "train.scenes=procedural:small:0-2",
    "train.episodes_per_update=1",
    "train.workers=1",
    "train.save_every=1",
    "train.minibatches=2",
    "train.epochs=1",
    "episode.max_steps_base=40",
    "episode.max_steps_per_m2=0",
]


@pytest.fixture(scope="module")
def cfg():
    return compose(train_overrides([]))


def test_train_overrides_put_user_choices_last():
    base = train_overrides([])
    assert base[:2] == ["planner=ncm", "sim=grid"] and base[2] in ("+train=default", "train=default")
    assert train_overrides(["sim=pybullet", "seed=3"]) == ["planner=ncm", base[2], "sim=pybullet", "seed=3"]
    assert compose(base).train.epochs == 4  # composes either way


def test_gae_by_hand():
    r = np.array([1.0, 0.0, 2.0])
    v = np.array([0.5, 0.2, 1.0])
    g, lam = 0.9, 0.8
    d2 = 2.0 + g * 3.0 - 1.0
    d1 = 0.0 + g * 1.0 - 0.2
    d0 = 1.0 + g * 0.2 - 0.5
    expect = [d0 + g * lam * (d1 + g * lam * d2), d1 + g * lam * d2, d2]
    np.testing.assert_allclose(gae(r, v, 3.0, g, lam), expect)


def test_gamma_steps_discounts_by_the_cycle_length():
    r = np.array([1.0, 0.0, 2.0])
    v = np.array([0.5, 0.2, 1.0])
    cycles = np.array([25, 5, 50])
    g, lam = cycle_discounts(0.9, 0.8, cycles, 25.0)
    np.testing.assert_allclose(g, [0.9, 0.9**0.2, 0.9**2])
    np.testing.assert_allclose(lam, [0.8, 0.8**0.2, 0.8**2])
    d2 = 2.0 + g[2] * 3.0 - 1.0
    d1 = 0.0 + g[1] * 1.0 - 0.2
    d0 = 1.0 + g[0] * 0.2 - 0.5
    expect = [d0 + g[0] * lam[0] * (d1 + g[1] * lam[1] * d2), d1 + g[1] * lam[1] * d2, d2]
    np.testing.assert_allclose(gae(r, v, 3.0, g, lam), expect)
    # Cycles of exactly gamma_steps are the per-decision discount; without the key nothing changes.
    same = cycle_discounts(0.9, 0.8, np.array([25, 25, 25]), 25.0)
    np.testing.assert_allclose(gae(r, v, 3.0, *same), gae(r, v, 3.0, 0.9, 0.8))
    g0, l0 = cycle_discounts(0.9, 0.8, cycles, None)
    assert g0.tolist() == [0.9] * 3 and l0.tolist() == [0.8] * 3
    with pytest.raises(NcmError, match="gamma_steps"):
        PPOSettings.from_cfg(OmegaConf.merge(compose([]).train, {"gamma_steps": 0}))


def test_a_rollout_records_each_cycles_length(tmp_path):
    cfg = compose(train_overrides(TINY))
    torch.manual_seed(0)
    payload = weights_as_bytes(model_payload(actor_from_cfg(cfg.planner)))
    ep = rollout_episode(OmegaConf.to_container(cfg, resolve=True), payload, "procedural:small:0", 0)
    assert ep.decisions > 0 and len(ep.cycle_steps) == ep.decisions
    assert (ep.cycle_steps > 0).all() and int(ep.cycle_steps.sum()) == int(ep.result["steps"]) - ep.records[0].step


def test_cycle_rewards_count_steps_and_new_area():
    r = cycle_rewards([0, 25, 40], [0.1, 0.3, 0.35], 60, 0.5, 80.0, -0.015, 0.005)
    np.testing.assert_allclose(r, [-0.015 * 25 + 0.005 * 0.2 * 80, -0.015 * 15 + 0.005 * 0.05 * 80, -0.015 * 20 + 0.005 * 0.15 * 80])


def test_critic_obs_and_forward(cfg):
    h, w = 50, 80
    geometry = GridGeometry((h, w), 0.1, (0.0, 0.0))
    explored = np.zeros((h, w), bool)
    explored[:, :40] = True
    occ = OccupancyMap(geometry, explored, np.zeros((h, w), bool))
    truth = np.ones((h, w), bool)
    maps, scalars = critic_obs(occ, truth, np.array([[10, 10], [45, 70]]), 16)
    assert maps.shape == (CHANNELS, 16, 16) and maps.dtype == np.uint8 and scalars.shape == (SCALARS,)
    assert maps[3].sum() == 2 * 255  # both robots survive the pooling
    # The map is padded to a square (80 x 80 cells -> 16 x 16): explored = the top-left 10 x 8 pixels.
    assert maps[0, :10, :8].min() == 255 and maps[0, 10:].max() == 0 and maps[0, :, 8:].max() == 0
    assert maps[2, :10].min() == 255 and maps[2, 10:].max() == 0
    np.testing.assert_allclose(scalars[:2], [h * w * 0.01 / 100, h * 40 * 0.01 / 100], rtol=1e-5)
    critic = Critic.from_cfg(cfg.train)
    m, s = critic_obs(occ, truth, np.array([[10, 10]]), int(cfg.train.critic_size))
    out = critic(torch.from_numpy(np.stack([m, m])), torch.from_numpy(np.stack([s, s])))
    assert out.shape == (2,) and torch.isfinite(out).all()


def synthetic_batch(cfg, n=24, seed=0) -> RolloutBatch:
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    actor = actor_from_cfg(cfg.planner)
    graphs, actions = [], []
    for _ in range(n):
        nr, nf, nw, ng = 3, int(rng.integers(2, 15)), int(rng.integers(0, 5)), int(rng.integers(0, 5))
        reach = np.ones((3, nf), bool)
        g = GraphInput(
            *(rng.uniform(-1, 1, (k, 2)).astype(np.float32) for k in (nr, nf, nw, ng)),
            rng.uniform(0, 2, (nr, nf)).astype(np.float32), reach,
            rng.uniform(0, 2, (nr, nw)).astype(np.float32), rng.uniform(0, 2, (nf, ng)).astype(np.float32),
        )
        graphs.append(g)
        actions.append(rng.integers(nf, size=nr))
    from ncm_cli.ncm.graph import collate
    from ncm_cli.train.batching import padded_actions

    with torch.no_grad():
        logp, _ = actor.evaluate(collate(graphs), padded_actions(actions))
    size = int(cfg.train.critic_size)
    maps = torch.from_numpy(rng.integers(0, 256, (n, CHANNELS, size, size), dtype=np.uint8))
    adv = torch.from_numpy(rng.normal(size=n)).float()
    values = torch.zeros(n)
    from ncm_cli.ncm.planner import Decision

    records = [Decision(0, g, a, 0.0) for g, a in zip(graphs, actions)]
    batch = RolloutBatch(records, logp, maps, torch.rand(n, SCALARS), values, adv, adv + values, torch.ones(n))
    return actor, batch


def test_ppo_update_changes_parameters_and_lowers_the_loss(cfg):
    actor, data = synthetic_batch(cfg)
    critic = Critic.from_cfg(cfg.train)
    # Two mini-batches of 12 (the defaults' 12 mini-batches of 2 would normalise advantages
    # over pairs: too noisy to promise a lower full-batch loss).
    settings = replace(PPOSettings.from_cfg(cfg.train), minibatches=2)
    optimizer = torch.optim.Adam(
        [{"params": list(actor.parameters()), "lr": float(cfg.train.lr_actor)},
         {"params": list(critic.parameters()), "lr": float(cfg.train.lr_critic)}],
        eps=float(cfg.train.adam_eps),
    )
    before = [p.detach().clone() for p in actor.parameters()]
    critic_before = [p.detach().clone() for p in critic.parameters()]
    loss_before = clipped_objective(actor, critic, data, settings)
    stats = ppo_update(actor, critic, optimizer, data, settings, np.random.default_rng(0))
    loss_after = clipped_objective(actor, critic, data, settings)
    assert loss_after < loss_before
    assert any(not torch.equal(a, b) for a, b in zip(before, actor.parameters()))
    assert any(not torch.equal(a, b) for a, b in zip(critic_before, critic.parameters()))
    assert {"pg_loss", "v_loss", "entropy", "approx_kl", "clipfrac", "explained_var", "grad_norm"} <= set(stats)


def test_decision_weights_give_each_episode_its_share():
    assert np.array_equal(decision_weights([3, 0, 5], 0.0), np.ones(8))
    w = decision_weights([2, 0, 6, 20], 1.0)
    assert len(w) == 28 and w.mean() == pytest.approx(1.0)
    sums = [w[:2].sum(), w[2:8].sum(), w[8:].sum()]
    assert sums == pytest.approx([28 / 3] * 3)
    w = decision_weights([4, 16], 0.5)
    assert w[0] / w[-1] == pytest.approx(2.0)
    assert decision_weights([0, 0], 1.0).size == 0


def test_the_policy_loss_is_the_weighted_sum_of_each_decisions_loss(cfg):
    actor, data = synthetic_batch(cfg, n=6)
    critic = Critic.from_cfg(cfg.train)
    # No value term, a large entropy term: the loss is the policy and entropy terms alone.
    settings = replace(PPOSettings.from_cfg(cfg.train), vf_coef=0.0, ent_coef=0.5)
    idx = np.arange(6)
    with torch.no_grad():
        alone = [ppo_losses(actor, critic, data, np.array([i]), data.advantages[i : i + 1], settings, 1)[1] for i in idx]
        weights = [0.0, 2.0, 0.5, 1.0, 0.0, 2.5]
        data.weights = torch.tensor(weights)
        loss, together = ppo_losses(actor, critic, data, idx, data.advantages, settings, 6)
    weighted_pg = sum(w * a["pg_loss"] for w, a in zip(weights, alone))
    weighted_entropy = sum(w * a["entropy"] for w, a in zip(weights, alone))
    assert together["pg_loss"] == pytest.approx(weighted_pg, rel=1e-4, abs=1e-6)
    assert weighted_pg != pytest.approx(sum(a["pg_loss"] for a in alone), rel=1e-3)
    assert float(loss) == pytest.approx((weighted_pg - 0.5 * weighted_entropy) / 6, rel=1e-4, abs=1e-6)


class _ZeroValues:
    """A stand-in policy with its own critic that values every state 0."""

    def values(self, records):
        return np.zeros(len(records))


def _episode(decisions: int) -> EpisodeRollout:
    return EpisodeRollout(
        scene="s", seed=0, records=[("decision", decisions, k) for k in range(decisions)],
        log_probs=np.zeros(decisions), maps=np.zeros((decisions, 1, 2, 2), dtype=np.uint8),
        scalars=np.zeros((decisions, 1), dtype=np.float32), rewards=np.ones(decisions),
        final_map=np.zeros((1, 2, 2), dtype=np.uint8), final_scalars=np.zeros(1, dtype=np.float32),
        terminal=True, result={}, wall_s=0.0, final_record=("end", decisions), cycle_steps=np.full(decisions, 5),
    )


def test_a_rollout_batch_weighs_each_episodes_records_by_its_length():
    episodes = [_episode(2), _episode(0), _episode(6)]
    batch = RolloutBatch.from_episodes(episodes, None, 0.99, 0.95, policy=_ZeroValues(), weight_power=1.0)
    assert [r[1] for r in batch.records] == [2, 2] + [6] * 6
    assert batch.weights.tolist() == pytest.approx([2.0] * 2 + [2 / 3] * 6)
    plain = RolloutBatch.from_episodes(episodes, None, 0.99, 0.95, policy=_ZeroValues())
    assert plain.weights.tolist() == [1.0] * 8
    assert torch.equal(plain.advantages, batch.advantages)


def test_chunks_cover_the_minibatch_within_budget():
    costs = np.array([10, 200, 30, 30, 500, 5])
    idx = np.array([0, 1, 2, 3, 4, 5])
    out = chunks(idx, costs, 400)
    assert sorted(np.concatenate(out).tolist()) == idx.tolist()
    for c in out:
        assert len(c) == 1 or costs[c].max() * len(c) <= 400


def test_training_scenes_refuse_shared_scene_maps(cfg, tmp_path):
    assert len(check_training_scenes("procedural:small,middle:0-4", cfg)) == 10
    for spec in (str(SHARED_SCENES), str(SHARED_SCENES / "ipa" / "lab_ipa.yaml"), f"procedural:small:0,{SHARED_SCENES}/x.yaml"):
        with pytest.raises(NcmError, match="shared/scenes"):
            check_training_scenes(spec, cfg)


def test_train_refuses_bad_configs(tmp_path):
    with pytest.raises(NcmError, match="planner=ncm"):
        train_cli(compose(train_overrides(["planner=coscan", f"out={tmp_path}"])))
    with pytest.raises(NcmError, match="nothing to learn"):
        train_cli(compose(train_overrides(["planner.affinity=geodesic", f"out={tmp_path}"])))
    with pytest.raises(NcmError, match="0 only with train.warmstart"):  # no PPO and no warm start: nothing to run
        train_cli(compose(train_overrides(["train.updates=0", f"out={tmp_path}"])))
    with pytest.raises(NcmError, match="no checkpoint.pt"):
        train_cli(None, resume_dir=tmp_path)


def test_checkpoint_round_trip(cfg, tmp_path):
    actor, data = synthetic_batch(cfg, n=6)
    critic = Critic.from_cfg(cfg.train)
    optimizer = torch.optim.Adam(list(actor.parameters()) + list(critic.parameters()), lr=1e-3)
    ppo_update(actor, critic, optimizer, data, PPOSettings.from_cfg(cfg.train), np.random.default_rng(0))
    rng = np.random.default_rng(5)
    rng.random(3)
    save_checkpoint(tmp_path, actor, critic, optimizer, rng, {"update": 7, "env_steps": 100, "episodes": 3, "wall_s": 1.0}, cfg)
    expected_draw = rng.random()
    payload = read_checkpoint(tmp_path)
    actor2 = actor_from_cfg(cfg.planner)
    critic2 = Critic.from_cfg(cfg.train)
    optimizer2 = torch.optim.Adam(list(actor2.parameters()) + list(critic2.parameters()), lr=1e-3)
    rng2 = np.random.default_rng(0)
    counters = restore(payload, tmp_path / "checkpoint.pt", actor2, critic2, optimizer2, rng2)
    assert counters["update"] == 7 and rng2.random() == expected_draw
    for a, b in zip(list(actor.parameters()) + list(critic.parameters()), list(actor2.parameters()) + list(critic2.parameters())):
        assert torch.equal(a, b)
    assert optimizer2.state_dict()["state"].keys() == optimizer.state_dict()["state"].keys()
    # The planner loads the run's model.pt.
    from ncm_cli.planners import make_planner

    pcfg = cfg.planner.copy()
    pcfg.checkpoint = str(tmp_path)
    assert make_planner(pcfg).actor.arch == actor.arch
    # Corrupt checkpoint: one line.
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(NcmError) as err:
        train_cli(None, resume_dir=tmp_path)
    assert "corrupt" in str(err.value) and "\n" not in str(err.value)


def test_init_from_a_training_checkpoint_starts_actor_and_critic(cfg, tmp_path):
    """train.init=<checkpoint.pt>: the fine-tune starts from its actor and its critic (a model file
    has no critic), may widen planner.dist_clip, and keeps its own optimiser and counters."""
    actor, data = synthetic_batch(cfg, n=6)
    critic = Critic.from_cfg(cfg.train)
    optimizer = torch.optim.Adam(list(actor.parameters()) + list(critic.parameters()), lr=1e-3)
    ppo_update(actor, critic, optimizer, data, PPOSettings.from_cfg(cfg.train), np.random.default_rng(0))
    counters = {"update": 7, "env_steps": 100, "episodes": 3, "wall_s": 1.0}
    (tmp_path / "old").mkdir()
    save_checkpoint(tmp_path / "old", actor, critic, optimizer, np.random.default_rng(0), counters, cfg)
    wider = 2 * float(cfg.planner.dist_clip)
    fine = compose(train_overrides(TINY + [f"train.init={tmp_path / 'old' / 'checkpoint.pt'}", f"planner.dist_clip={wider}"]))
    trainer = Trainer(fine, tmp_path / "new")
    assert trainer.actor.arch.dist_clip == wider and trainer.counters["update"] == 0
    for a, b in zip(list(actor.parameters()) + list(critic.parameters()),
                    list(trainer.actor.parameters()) + list(trainer.critic.parameters())):
        assert torch.equal(a, b)
    assert not trainer.optimizer.state_dict()["state"]
    # A model file starts the actor only.
    from_model = Trainer(compose(train_overrides(TINY + [f"train.init={tmp_path / 'old' / 'model.pt'}"])), tmp_path / "m")
    assert all(torch.equal(a, b) for a, b in zip(actor.parameters(), from_model.actor.parameters()))
    assert not all(torch.equal(a, b) for a, b in zip(critic.parameters(), from_model.critic.parameters()))


def test_tiny_training_run_then_resume(tmp_path, monkeypatch):
    run = tmp_path / "run"
    cfg = compose(train_overrides(TINY + ["train.updates=1", "train.device=cpu", f"out={run}"]))
    assert train_cli(cfg) == run
    rows = runio.read_csv(run / "metrics.csv")
    assert [r["update"] for r in rows] == ["1"]
    assert int(rows[0]["env_steps"]) > 0 and float(rows[0]["coverage_mean"]) > 0
    assert (run / "checkpoint.pt").is_file() and (run / "model.pt").is_file() and (run / "config.yaml").is_file()
    first = read_checkpoint(run)
    assert first["counters"]["update"] == 1

    with pytest.raises(NcmError, match="already holds a training run"):
        train_cli(cfg)
    with pytest.raises(NcmError, match="cannot apply overrides"):
        train_cli(None, resume_dir=run, overrides=["train.no_such_key=3"])

    assert not list(run.glob("model_u*.pt"))  # train.snapshot_every 0: model.pt alone
    powers = []
    build = RolloutBatch.from_episodes

    def spy(*args, **kwargs):
        powers.append(kwargs.get("weight_power"))
        return build(*args, **kwargs)

    monkeypatch.setattr(RolloutBatch, "from_episodes", staticmethod(spy))
    train_cli(None, resume_dir=run, overrides=[f"resume={run}", "train.updates=2", "train.lr_actor=1.0e-4",
                                               "train.snapshot_every=2", "train.gamma_steps=25", "train.episode_weight=0.5"])
    assert powers == [0.5]  # the resumed run's update built its batch with the new power
    rows = runio.read_csv(run / "metrics.csv")
    assert [r["update"] for r in rows] == ["1", "2"]
    assert [p.name for p in run.glob("model_u*.pt")] == ["model_u2.pt"]
    snapshot = torch.load(run / "model_u2.pt", weights_only=True)
    latest = torch.load(run / "model.pt", weights_only=True)
    assert all(torch.equal(snapshot["actor"][k], latest["actor"][k]) for k in latest["actor"])
    # A learning rate given on resume replaces the one in the saved optimizer state.
    lrs = [g["lr"] for g in read_checkpoint(run)["optimizer"]["param_groups"]]
    assert lrs == [1.0e-4, float(cfg.train.lr_critic)]
    assert int(rows[1]["env_steps"]) > int(rows[0]["env_steps"])
    second = read_checkpoint(run)
    assert second["counters"]["update"] == 2
    assert all(v.device.type == "cpu" for v in second["actor"].values())
    # The run's model learnt on the bounded graph of a new model.
    assert second["arch"]["history_max_nodes"] == cfg.planner.new_model_history_max_nodes > 0
    changed = any(not torch.equal(first["actor"][k], second["actor"][k]) for k in first["actor"])
    assert changed
    import yaml

    history = yaml.safe_load((run / "commands.yaml").read_text())
    assert [h["first_update"] for h in history] == [1, 2]  # every invocation, in order
    assert not any("first_warmstart_iteration" in h for h in history)  # no warm start in this run
    assert all(h["host"] and "torch" in h["packages"] for h in history)


def test_train_device_auto_cpu_cuda(monkeypatch):
    from ncm_cli.train.ppo import learner_device

    assert learner_device("cpu") == "cpu"
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert learner_device("auto") == "cpu"
    with pytest.raises(NcmError, match="train.device=cuda, but torch sees no CUDA GPU"):
        learner_device("cuda")
    with pytest.raises(NcmError, match="train.device='gpu' is not valid"):
        learner_device("gpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert learner_device("auto") == learner_device("cuda") == "cuda"


def assert_train_refuses_in_one_line(tmp_path, override: str, message: str) -> None:
    """``ncm train`` with ``override``: exit 2, one stderr line holding ``message``, no run dir."""
    import subprocess
    import sys

    run = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "ncm_cli.cli", "train", *TINY, override, f"out={run}"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr, proc.stderr
    assert not run.exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without a CUDA GPU")
def test_training_on_cuda_without_a_gpu_is_one_line_before_any_rollout(tmp_path):
    assert_train_refuses_in_one_line(tmp_path, "train.device=cuda", "train.device=cuda")


def test_an_episode_weight_outside_0_1_is_one_line_before_any_rollout(tmp_path):
    assert_train_refuses_in_one_line(tmp_path, "train.episode_weight=2", "train.episode_weight=2 is not valid: expected a number >= 0 and <= 1")


def test_a_negative_snapshot_interval_is_one_line_before_any_rollout(tmp_path):
    assert_train_refuses_in_one_line(tmp_path, "train.snapshot_every=-1", "train.snapshot_every=-1 is not valid: expected an integer >= 0")


def test_the_learner_moves_to_its_device_and_back(cfg, monkeypatch):
    """ppo_update runs on train.device and hands actor, critic and optimiser back on the CPU, also
    when the update fails; on the CPU nothing moves and the optimiser keeps its parameters."""
    from ncm_cli.train import ppo

    actor, data = synthetic_batch(cfg, n=4)
    critic = Critic.from_cfg(cfg.train)
    optimizer = torch.optim.Adam(list(actor.parameters()) + list(critic.parameters()), lr=1e-3, foreach=True)
    settings = replace(PPOSettings.from_cfg(cfg.train), device="cpu")
    held = [id(p) for p in optimizer.param_groups[0]["params"]]
    ppo_update(actor, critic, optimizer, data, settings, np.random.default_rng(0))
    assert optimizer.state and [id(p) for p in list(actor.parameters()) + list(critic.parameters())] == held
    state = [v for s in optimizer.state.values() for v in s.values()] + list(actor.parameters())
    assert all(v.device.type == "cpu" for v in state)
    moves = []
    monkeypatch.setattr(ppo, "move_learner", lambda a, c, o, device: moves.append(device))
    ppo_update(actor, critic, optimizer, data, replace(settings, device="cuda"), np.random.default_rng(0))
    assert moves == ["cuda", "cpu"]
    monkeypatch.setattr(ppo, "_epochs", lambda *args: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        ppo_update(actor, critic, optimizer, data, replace(settings, device="cuda"), np.random.default_rng(0))
    assert moves[-2:] == ["cuda", "cpu"]


def test_a_run_started_from_an_unbounded_model_resumes_unbounded(cfg, tmp_path):
    """planner.history_max_nodes null takes train.init's value; the checkpoint's config records
    that number, so that a resume rebuilds the same actor (not a new model's cap)."""
    from ncm_cli.ncm.io import save_model
    from ncm_cli.train.checkpoint import checkpoint_config

    pcfg = cfg.planner.copy()
    pcfg.history_max_nodes = 0
    (tmp_path / "old").mkdir()
    save_model(actor_from_cfg(pcfg), tmp_path / "old" / "model.pt")
    trainer = Trainer(compose(train_overrides(TINY + [f"train.init={tmp_path / 'old' / 'model.pt'}"])), tmp_path / "run")
    assert trainer.cfg.planner.history_max_nodes is None and trainer.actor.arch.history_max_nodes == 0
    save_checkpoint(tmp_path / "run", trainer.actor, trainer.critic, trainer.optimizer, trainer.rng, trainer.counters, trainer.cfg)
    payload = read_checkpoint(tmp_path / "run")
    stored = checkpoint_config(payload, tmp_path / "run" / "checkpoint.pt")
    assert stored.planner.history_max_nodes == 0 and trainer.cfg.planner.history_max_nodes is None
    resumed = Trainer(stored, tmp_path / "run", payload)
    assert resumed.actor.arch == trainer.actor.arch
    # The run's config.yaml names the same cap from the start, before any checkpoint rewrites it.
    trainer.write_run_config()
    written = OmegaConf.load(tmp_path / "run" / "config.yaml")
    assert written.planner.history_max_nodes == 0


@pytest.mark.slow
def test_parallel_workers(tmp_path):
    cfg = compose(train_overrides(TINY + ["train.updates=1", "train.episodes_per_update=2", "train.workers=2", f"out={tmp_path}"]))
    train_cli(cfg)
    rows = runio.read_csv(tmp_path / "metrics.csv")
    assert rows[0]["episodes"] == "2"


def test_resume_may_set_a_key_added_after_the_run_began():
    from omegaconf import open_dict

    from ncm_cli.train.trainer import apply_resume_overrides

    stored = compose(train_overrides(["train.updates=1"]))
    with open_dict(stored):
        del stored.episode["frontier_reachability"]  # a run from before the key existed
    out = apply_resume_overrides(stored, ["episode.frontier_reachability=known", "train.updates=3"])
    assert out.episode.frontier_reachability == "known" and out.train.updates == 3
    with pytest.raises(NcmError, match="cannot apply overrides"):
        apply_resume_overrides(stored, ["episode.no_such_key=1"])
    assert "frontier_reachability" not in apply_resume_overrides(stored, ["train.updates=2"]).episode


def test_the_weights_reach_the_workers_without_shared_memory_handles(tmp_path):
    """Tensors pickled for a pool travel as file descriptors fetched from a server thread here,
    which prints a traceback when a worker dies mid-fetch; the pool ships bytes instead."""
    from multiprocessing.reduction import ForkingPickler

    from ncm_cli.ncm.io import model_payload
    from ncm_cli.train.rollout import actor_for, weights_as_bytes

    actor = Trainer(compose(train_overrides(TINY)), tmp_path).actor
    wire = bytes(ForkingPickler.dumps(weights_as_bytes(model_payload(actor))))
    # torch's reducers (any sharing strategy: descriptors on Linux, named files on macOS)
    assert b"torch.multiprocessing" not in wire
    assert b"torch.multiprocessing" in bytes(ForkingPickler.dumps(model_payload(actor)))  # what it guards against
    received = actor_for(ForkingPickler.loads(wire))
    for name, tensor in actor.state_dict().items():
        assert torch.equal(received.state_dict()[name], tensor), name


@needs_proc
def test_a_killed_rollout_worker_is_one_line_and_the_run_resumes(tmp_path):
    run = tmp_path / "run"
    train_cli(compose(train_overrides(TINY + ["train.updates=1", f"out={run}"])))
    proc = start_ncm("train", f"resume={run}", "train.updates=2", "train.workers=2", "train.episodes_per_update=2",
                     "train.scenes=procedural:mp3d-large:0-1", "episode.max_steps_base=3000")
    kill_a_worker(proc)
    stderr = stderr_after_a_worker_died(proc)
    assert f"checkpoint holds update 1: continue with `ncm train resume={run}`" in stderr
    assert read_checkpoint(run)["counters"]["update"] == 1
