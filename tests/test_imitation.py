"""The DAgger warm start (train.warmstart): labels, the fit, the trainer stage and its resume."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import yaml
from omegaconf import OmegaConf

from ncm_cli.config import compose
from ncm_cli.errors import NcmError
from ncm_cli.experiments import runio
from ncm_cli.experiments.replot import replot
from ncm_cli.ncm.planner import actor_from_cfg
from ncm_cli.ncm.io import model_payload
from ncm_cli.train.checkpoint import read_checkpoint
from ncm_cli.train.critic import Critic
from ncm_cli.train.imitation import (
    GRAPH_FIELDS, Buffer, fit, label_losses, labelled_episode, load_warmstart_state, node_indices,
    save_warmstart_state, teacher_config,
)
from ncm_cli.train.rollout import weights_as_bytes
from ncm_cli.train.trainer import train_cli, train_overrides

SHORT = [
    "scene=procedural:small:0",
    "train.scenes=procedural:small:0-2",
    "train.workers=1",
    "episode.max_steps_base=60",
    "episode.max_steps_per_m2=0",
]


def cfg_of(*extra: str):
    return compose(train_overrides(SHORT + ["train.warmstart=coscan", *extra]))


def test_node_indices_match_goals_to_nodes():
    nodes = np.array([[1, 2], [3, 4], [5, 6]])
    goals = np.array([[3, 4], [-1, -1], [9, 9], [1, 2]])
    assert node_indices(nodes, goals).tolist() == [1, -1, -1, 0]
    assert node_indices(np.zeros((0, 2), np.int64), goals).tolist() == [-1] * 4


def episode_pair(cfg, scene="procedural:small:1", seed=3):
    actor = actor_from_cfg(cfg.planner)
    payload = weights_as_bytes(model_payload(actor))
    container = OmegaConf.to_container(cfg, resolve=True)
    teacher = teacher_config(cfg)
    return actor, [labelled_episode(container, payload, teacher, scene, seed, drives) for drives in (True, False)]


def test_a_teacher_driven_episode_is_the_teachers_own_and_every_plan_is_labelled():
    from ncm_cli.episode import run_episode

    cfg = cfg_of()
    _, (teacher_ep, student_ep) = episode_pair(cfg)
    coscan = run_episode(compose(SHORT + ["sim=grid", "planner=coscan"]), "procedural:small:1", 3)
    assert teacher_ep.result["steps"] == coscan.steps and teacher_ep.result["coverage"] == coscan.coverage
    assert teacher_ep.result["plans"] == coscan.plans == len(teacher_ep.graphs)
    for ep in (teacher_ep, student_ep):
        assert len(ep.graphs) == len(ep.labels) == len(ep.rewards) == len(ep.maps) > 0
        assert ep.labelled > 0 and 0 <= ep.agreed <= ep.labelled
        for graph, label in zip(ep.graphs, ep.labels):
            assert label.shape == (len(graph.xy_r),)
            ok = label >= 0
            assert graph.reach_rf[np.flatnonzero(ok), label[ok]].all()  # labels are reachable nodes
    # The student drives otherwise: an untrained actor does not repeat CoScan's episode.
    assert student_ep.result["steps"] != teacher_ep.result["steps"] or student_ep.agreed < student_ep.labelled


def test_a_privileged_teacher_is_handed_the_truth_and_labels_the_students_graphs():
    """train.warmstart=coscan_oracle: the loop hands the truth to the wrapper, which passes it on."""
    from ncm_cli.episode import run_episode

    cfg = cfg_of("train.warmstart=coscan_oracle")
    _, (teacher_ep, _) = episode_pair(cfg)
    oracle = run_episode(compose(SHORT + ["sim=grid", "planner=coscan_oracle"]), "procedural:small:1", 3)
    assert teacher_ep.result["steps"] == oracle.steps and teacher_ep.result["plans"] == oracle.plans
    assert teacher_ep.labelled > 0


def test_fitting_the_labels_raises_their_likelihood_and_fits_the_critic():
    cfg = cfg_of("train.warmstart_epochs=6", "train.warmstart_minibatch=16")
    actor, episodes = episode_pair(cfg)
    critic = Critic.from_cfg(cfg.train)
    buffer = Buffer.empty()
    buffer.add(episodes, critic, 0.99, keep=5)
    idx = np.arange(len(buffer))

    def nll() -> float:
        with torch.no_grad():
            total, _, count = label_losses(actor, buffer.graphs, buffer.labels, idx)
        return float(total) / count

    before = nll()
    optimizer = torch.optim.Adam([{"params": list(actor.parameters()), "lr": 1e-3},
                                  {"params": list(critic.parameters()), "lr": 1e-3}])
    stats = fit(actor, critic, optimizer, buffer, cfg.train, np.random.default_rng(0))
    assert nll() < 0.8 * before, (before, nll())
    assert np.isfinite(stats["label_loss"]) and np.isfinite(stats["v_loss"])


def test_the_buffer_keeps_only_the_last_iterations(tmp_path):
    cfg = cfg_of()
    _, episodes = episode_pair(cfg)
    critic = Critic.from_cfg(cfg.train)
    buffer = Buffer.empty()
    for _ in range(3):
        buffer.add(episodes, critic, 0.99, keep=2)
    per_iteration = sum(len(ep.graphs) for ep in episodes)
    maps, scalars, returns = buffer.tensors()
    assert len(buffer) == len(buffer.labels) == len(maps) == len(returns) == 2 * per_iteration


def test_warm_start_then_ppo_saves_resumes_and_records_the_teacher_beside_the_student(tmp_path):
    run = tmp_path / "run"
    cfg = cfg_of("train.warmstart_iterations=2", "train.warmstart_episodes=2", "train.updates=1",
                 "train.episodes_per_update=1", "train.minibatches=2", "train.epochs=1", "train.device=cpu",
                 f"out={run}")
    # updates=0: the warm start alone (one iteration here), its actor in model.pt, no PPO update.
    first = OmegaConf.merge(cfg, {"train": {"warmstart_iterations": 1, "updates": 0}})
    train_cli(first)
    rows = runio.read_csv(run / "warmstart.csv")
    assert [r["iteration"] for r in rows] == ["1"]
    assert float(rows[0]["teacher_steps_mean"]) > 0 and float(rows[0]["student_steps_mean"]) > 0
    assert 0.0 <= float(rows[0]["agreement"]) <= 1.0
    assert read_checkpoint(run)["counters"]["update"] == 0
    assert read_checkpoint(run)["counters"]["warmstart_iteration"] == 1
    assert (run / "model.pt").is_file() and not (run / "metrics.csv").exists()
    assert (run / "warmstart_curve.png").stat().st_size > 0
    # `ncm plot` on a warm start alone draws its curve (no metrics.csv to draw a training curve from).
    (run / "warmstart_curve.png").unlink()
    assert [p.name for p in replot(run)] == ["warmstart_curve.png"]
    # On resume the warm start goes on to its new count, then PPO runs.
    train_cli(None, resume_dir=run, overrides=["train.updates=1", "train.warmstart_iterations=2"])
    assert [r["iteration"] for r in runio.read_csv(run / "warmstart.csv")] == ["1", "2"]
    assert read_checkpoint(run)["counters"]["update"] == 1
    assert read_checkpoint(run)["counters"]["warmstart_iteration"] == 2
    assert not (run / "warmstart_state.pt").exists()  # PPO has begun: the warm start's buffer is dropped
    # commands.yaml says what each invocation ran: the warm start alone, then iteration 2 and update 1.
    history = yaml.safe_load((run / "commands.yaml").read_text())
    assert [(h.get("first_warmstart_iteration"), h.get("first_update")) for h in history] == [(1, None), (2, 1)]
    assert "first_update" not in history[0]  # left out, not written as null
    assert sorted(p.name for p in replot(run)) == ["training_curve.png", "warmstart_curve.png"]


def test_plot_of_a_warm_start_without_iterations_is_one_line(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    runio.write_csv(run / "warmstart.csv", [], ["iteration"])
    with pytest.raises(NcmError, match="holds no warm-start iteration yet"):
        replot(run)
    # Beside a metrics.csv that has no row yet, the warm start's rows still draw.
    runio.write_csv(run / "metrics.csv", [], ["update"])
    with pytest.raises(NcmError, match="holds no updates yet"):
        replot(run)
    runio.write_csv(run / "warmstart.csv", [{"iteration": 1, "teacher_steps_mean": 90, "student_steps_mean": 99,
                                             "agreement": 0.5, "label_loss": 1.7}], ["iteration", "teacher_steps_mean",
                                             "student_steps_mean", "agreement", "label_loss"])
    assert [p.name for p in replot(run)] == ["warmstart_curve.png"]
    for name in ("warmstart.csv", "metrics.csv"):
        (run / name).unlink()
    with pytest.raises(NcmError, match="holds no metrics.csv or warmstart.csv"):
        replot(run)


def test_a_resumed_warm_start_fits_what_the_uninterrupted_one_fits(tmp_path):
    """The buffer and the imitation optimizer are saved with each iteration, so a run stopped
    after iteration 1 and resumed ends with the weights of the run that never stopped."""
    settings = ["train.warmstart_episodes=2", "train.updates=0", "train.device=cpu", "train.learner_threads=1"]
    whole, halves = tmp_path / "whole", tmp_path / "halves"
    train_cli(compose(train_overrides(SHORT + ["train.warmstart=coscan", "train.warmstart_iterations=2", *settings,
                                               f"out={whole}"])))
    train_cli(compose(train_overrides(SHORT + ["train.warmstart=coscan", "train.warmstart_iterations=1", *settings,
                                               f"out={halves}"])))
    state = torch.load(halves / "warmstart_state.pt", weights_only=True)
    assert state["iteration"] == 1 and int(state["buffer"]["sizes"].sum()) > 0
    train_cli(None, resume_dir=halves, overrides=["train.warmstart_iterations=2"])
    a = torch.load(whole / "model.pt", weights_only=True)["actor"]
    b = torch.load(halves / "model.pt", weights_only=True)["actor"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert runio.read_csv(whole / "warmstart.csv")[1]["label_loss"] == runio.read_csv(halves / "warmstart.csv")[1]["label_loss"]


def test_the_buffer_round_trips_through_its_payload():
    cfg = cfg_of()
    _, episodes = episode_pair(cfg)
    critic = Critic.from_cfg(cfg.train)
    buffer = Buffer.empty()
    buffer.add(episodes, critic, 0.99, keep=5)
    assert any(g.xy_w.size == 0 for g in buffer.graphs)  # the first plan has no history yet: empty arrays too
    back = Buffer.from_payload(buffer.payload())

    def same(x: Buffer, y: Buffer) -> None:
        assert x.sizes == y.sizes and len(x) == len(y)
        for g, h in zip(x.graphs, y.graphs):
            for name in GRAPH_FIELDS:
                assert np.array_equal(getattr(g, name), getattr(h, name)) and getattr(g, name).dtype == getattr(h, name).dtype
        assert all(np.array_equal(a, b) for a, b in zip(x.labels, y.labels))
        for a, b in zip(x.tensors(), y.tensors()):
            assert torch.equal(a, b)

    same(buffer, back)
    for b in (buffer, back):  # a loaded buffer drops its oldest iteration as the original does
        b.add(episodes[:1], critic, 0.99, keep=1)
    same(buffer, back)
    assert len(Buffer.from_payload(Buffer.empty().payload())) == 0
    broken = buffer.payload()
    broken["labels"]["shapes"] = broken["labels"]["shapes"][:-1]
    with pytest.raises(ValueError):
        Buffer.from_payload(broken)


def test_a_warm_start_state_that_does_not_fit_is_refused_with_its_reason(tmp_path):
    import pickle

    cfg = cfg_of()
    _, episodes = episode_pair(cfg)
    critic = Critic.from_cfg(cfg.train)
    actor = actor_from_cfg(cfg.planner)
    buffer = Buffer.empty()
    buffer.add(episodes, critic, 0.99, keep=5)

    def optimizer(lr: float):
        return torch.optim.Adam([{"params": list(actor.parameters()), "lr": lr},
                                 {"params": list(critic.parameters()), "lr": 1e-3}])

    assert "missing" in load_warmstart_state(tmp_path, 1, "coscan", optimizer(1e-3))[1]
    save_warmstart_state(tmp_path, 1, buffer, optimizer(1e-3), "coscan")
    assert "holds iteration 1, the checkpoint 2" in load_warmstart_state(tmp_path, 2, "coscan", optimizer(1e-3))[1]
    assert "labelled by coscan" in load_warmstart_state(tmp_path, 1, "greedy", optimizer(1e-3))[1]
    resumed = optimizer(1e-4)  # a rate given on resume replaces the saved one
    kept, why_not = load_warmstart_state(tmp_path, 1, "coscan", resumed)
    assert why_not == "" and len(kept) == len(buffer) and resumed.param_groups[0]["lr"] == 1e-4
    path = tmp_path / "warmstart_state.pt"
    path.write_bytes(path.read_bytes()[:1000])  # cut short
    assert "could not be read" in load_warmstart_state(tmp_path, 1, "coscan", optimizer(1e-3))[1]
    path.write_bytes(pickle.dumps(np.random.default_rng(0), protocol=2))  # an object: weights_only refuses it
    assert "could not be read" in load_warmstart_state(tmp_path, 1, "coscan", optimizer(1e-3))[1]


def test_resume_goes_on_with_the_next_warm_start_iteration(tmp_path):
    run = tmp_path / "run"
    cfg = cfg_of("train.warmstart_iterations=1", "train.warmstart_episodes=2", "train.updates=1",
                 "train.episodes_per_update=1", "train.minibatches=2", "train.epochs=1", f"out={run}")
    from ncm_cli.train.trainer import Trainer

    trainer = Trainer(cfg, run)
    trainer.counters["update"] = 0
    # Run the warm start alone (no PPO update), as if stopped right after it.
    from ncm_cli.train.rollout import RolloutPool

    pool = RolloutPool(1)
    from rich.progress import Progress

    with Progress(disable=True) as progress:
        run.mkdir(parents=True)
        trainer._warmstart(pool, OmegaConf.to_container(cfg, resolve=True), progress)
    assert read_checkpoint(run)["counters"] == {**trainer.counters}
    resumed = train_cli(None, resume_dir=run, overrides=["train.warmstart_iterations=2"])
    rows = runio.read_csv(resumed / "warmstart.csv")
    assert [r["iteration"] for r in rows] == ["1", "2"]
    assert read_checkpoint(run)["counters"]["update"] == 1


@pytest.mark.parametrize(
    "override, message",
    [
        ("train.warmstart=ncm", "the teacher must be another planner"),
        ("train.warmstart=nope", "nope"),
        ("train.warmstart_episodes=3", "must be even"),
        ("train.warmstart_iterations=0", "train.warmstart_iterations=0 is not valid: expected an integer >= 1"),
        ("train.updates=-1", "train.updates=-1 is not valid: expected an integer >= 0"),
    ],
)
def test_bad_warm_start_settings_are_one_line(tmp_path, override, message):
    with pytest.raises(NcmError, match=message):  # refused when composed (the schema) or when training starts
        train_cli(compose(train_overrides(SHORT + ["train.warmstart=coscan", override, f"out={tmp_path / 'r'}"])))


def test_warm_start_returns_discount_by_the_cycle_length_with_gamma_steps():
    from ncm_cli.train.imitation import LabelledEpisode, discounted_returns

    ep = LabelledEpisode(
        scene="s", seed=0, teacher_drives=True, graphs=[], labels=[], maps=np.zeros(0), scalars=np.zeros(0),
        rewards=np.array([1.0, 1.0]), final_map=np.zeros(0), final_scalars=np.zeros(0), terminal=True,
        agreed=0, labelled=0, result={}, wall_s=0.0, cycle_steps=np.array([50, 25]),
    )
    np.testing.assert_allclose(discounted_returns(ep, None, 0.9), [1.9, 1.0])  # per decision
    np.testing.assert_allclose(discounted_returns(ep, None, 0.9, 25.0), [1.0 + 0.81, 1.0])  # a 50-step cycle
