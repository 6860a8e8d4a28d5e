"""``ncm train``: rollouts in parallel workers -> PPO update -> metrics.csv / checkpoint, repeated.

Run directory (``out=`` or runs/train/<time>/): ``config.yaml`` (the composed config),
``metrics.csv`` (one row per update), ``checkpoint.pt`` (everything to resume), ``model.pt``
(the actor, for ``planner.checkpoint=``) and ``training_curve.png`` (metrics.csv up to the last
checkpoint); with ``train.warmstart``, ``warmstart.csv`` and ``warmstart_curve.png`` per DAgger
iteration and ``warmstart_state.pt`` (its buffer and optimizer, until the first PPO checkpoint);
``commands.yaml``, every invocation. ``resume=<run dir>`` reloads the checkpoint and the
config stored in it (plus any ``key=value`` overrides given again, e.g. ``train.updates=2000``),
drops metric rows newer than the checkpoint, and continues the update counter.
"""

from __future__ import annotations

import copy
import math
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf, open_dict
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from ncm_cli import stop
from ncm_cli.config import compose, to_yaml
from ncm_cli.config_schema import check_values
from ncm_cli.episode import check_episode_config
from ncm_cli.errors import NcmError, RunAborted
from ncm_cli.experiments import plots, runio
from ncm_cli.experiments.host import host_label, package_versions, utc_stamp
from ncm_cli.ncm.io import CHECKPOINT_FILE, model_payload, read_payload, resolve_model_path
from ncm_cli.train.checkpoint import (
    checkpoint_config, load_init_critic, read_checkpoint, restore, save_checkpoint, snapshot_name, stored_config,
)
from ncm_cli.train.critic import Critic
from ncm_cli.train.imitation import (
    WARMSTART_COLUMNS, WARMSTART_FILE, WARMSTART_STATE_FILE, Buffer, check_warmstart, fit, labelled_episode,
    load_warmstart_state, save_warmstart_state, teacher_config,
)
from ncm_cli.train.policy import LEARNED, as_policy, new_policy, policy_from_payload
from ncm_cli.train.ppo import PPOSettings, RolloutBatch, ppo_update
from ncm_cli.train.rollout import RolloutPool, default_workers, weights_as_bytes

METRICS_FILE = "metrics.csv"
METRIC_COLUMNS = [
    "update", "env_steps", "episodes", "decisions", "rollout_s", "update_s", "steps_per_s",
    "reward_mean", "return_mean", "coverage_mean", "episode_steps_mean", "complete_frac",
    "pg_loss", "v_loss", "entropy", "approx_kl", "clipfrac", "explained_var", "grad_norm", "wall_s",
]


def _root_has_train_group() -> bool:
    """Whether conf/config.yaml's defaults list already selects a `train` option."""
    import yaml

    from ncm_cli.config import config_dir

    root = yaml.safe_load((config_dir() / "config.yaml").read_text(encoding="utf-8")) or {}
    for item in root.get("defaults", []):
        if isinstance(item, dict) and "train" in item:
            return True
    return False


def train_overrides(user: list[str]) -> list[str]:
    """The overrides ``ncm train`` composes: the learned planner, the grid simulator and the train
    group (``+train=default`` until the root config lists it) first, then the planner's own
    ``train_defaults`` (conf/planner/ans_*.yaml: the ANS release's PPO settings) for the train.*
    keys the user does not set, so that the user's own choices win."""
    user = list(user)
    given = {o.split("=", 1)[0].lstrip("+~") for o in user}
    base = ["planner=ncm", "sim=grid", "train=default" if _root_has_train_group() else "+train=default"]
    base = [o for o in base if o.split("=", 1)[0].lstrip("+") not in given]
    planner = next((o.split("=", 1)[1] for o in reversed(user) if o.lstrip("+").startswith("planner=")), "ncm")
    own = [f"train.{k}={v}" for k, v in _planner_train_defaults(planner).items() if f"train.{k}" not in given]
    return base + own + user


def _planner_train_defaults(planner: str) -> dict:
    """``train_defaults`` of conf/planner/<planner>.yaml (empty when it has none or no such file)."""
    import yaml

    from ncm_cli.config import config_dir

    path = config_dir() / "planner" / f"{planner}.yaml"
    if "," in planner or not path.is_file():
        return {}
    return dict((yaml.safe_load(path.read_text(encoding="utf-8")) or {}).get("train_defaults") or {})


def check_training_scenes(spec: str, cfg: DictConfig) -> list[str]:
    """The scene specs of ``train.scenes``; NcmError for any under a ``shared/scenes`` folder
    (the evaluation maps must never be trained on)."""
    from ncm_cli.scene import resolve_scene_set

    def forbidden(item: str) -> bool:
        if item.startswith("procedural:"):
            return False
        parts = Path(item).expanduser().resolve().parts
        return any(a == "shared" and b == "scenes" for a, b in zip(parts, parts[1:]))

    for item in [spec, *[s.strip() for s in spec.split(",")]]:
        if item and forbidden(item):
            raise NcmError(f"train.scenes={spec!r} points into a shared/scenes folder: those maps are for evaluation only")
    specs = resolve_scene_set(spec, cfg)
    bad = [s for s in specs if forbidden(s)]
    if bad:
        raise NcmError(f"train.scenes resolves to evaluation maps under shared/scenes (e.g. {bad[0]}); refusing to train on them")
    return specs


def validate(cfg: DictConfig) -> None:
    if "train" not in cfg:
        raise NcmError("no `train` config group: compose with +train=default")
    name = cfg.planner.get("name")
    if name not in LEARNED:
        raise NcmError(f"ncm train trains the learned planners: use planner={' / '.join(LEARNED)} (got planner={name})")
    if name == "ncm" and str(cfg.planner.affinity) == "geodesic":
        raise NcmError("planner.affinity=geodesic has nothing to learn; train neural or correlation")
    t = cfg.train
    if name != "ncm" and t.get("warmstart") is not None:
        raise NcmError(f"train.warmstart labels mGNN graphs: it is for planner=ncm, not planner={name}")
    for key in ("episodes_per_update", "save_every", "epochs", "minibatches", "critic_size"):
        if int(t[key]) < 1:
            raise NcmError(f"train.{key} must be >= 1, got {t[key]}")
    if int(t.updates) < (0 if t.get("warmstart") is not None else 1):  # 0: the warm start alone, PPO later on resume
        raise NcmError(f"train.updates must be >= 1 (0 only with train.warmstart: imitation alone), got {t.updates}")
    if int(t.get("snapshot_every") or 0) < 0:
        raise NcmError(f"train.snapshot_every must be >= 0 (0: no snapshots), got {t.snapshot_every}")
    if t.workers is not None and int(t.workers) < 1:
        raise NcmError(f"train.workers must be >= 1 or null, got {t.workers}")
    check_episode_config(cfg)
    check_warmstart(t)


class Trainer:
    def __init__(self, cfg: DictConfig, run_dir: Path, resume_payload: dict | None = None):
        validate(cfg)
        self.cfg = cfg
        self.t = cfg.train
        self.run_dir = Path(run_dir)
        self.specs = check_training_scenes(str(self.t.scenes), cfg)
        self.settings = PPOSettings.from_cfg(self.t)
        torch.manual_seed(int(cfg.seed))
        self.rng = np.random.default_rng(int(cfg.seed))
        init = resolve_model_path(self.t.init) if self.t.init is not None and resume_payload is None else None
        if init is not None:
            init_payload = read_payload(init)
            self.policy = policy_from_payload(init_payload, init, cfg)
        else:
            self.policy = new_policy(cfg)
        self.actor = self.policy.module  # what PPO trains (NeuralCoMapping: the mGNN actor)
        self.actor.eval()
        # A policy with its own critic head (ANS) is its own critic: no privileged one then.
        self.critic = None if self.policy.own_critic else Critic.from_cfg(self.t)
        if init is not None and self.critic is not None:
            load_init_critic(init_payload, init, self.critic)
        groups = [{"params": list(self.actor.parameters()), "lr": float(self.t.lr_actor)}]
        if self.critic is not None:
            groups.append({"params": list(self.critic.parameters()), "lr": float(self.t.lr_critic)})
        self.optimizer = torch.optim.Adam(
            groups,
            eps=float(self.t.adam_eps),
            foreach=True,  # one kernel per step instead of one per parameter tensor
        )
        self.counters = {"update": 0, "env_steps": 0, "episodes": 0, "wall_s": 0.0}
        if resume_payload is not None:
            self.counters.update(
                restore(resume_payload, self.run_dir / CHECKPOINT_FILE, self.policy, self.critic, self.optimizer, self.rng)
            )
        self.rows = self._load_metrics() if resume_payload is not None else []
        self.workers = int(self.t.workers) if self.t.workers is not None else default_workers()
        self.workers = max(1, min(self.workers, int(self.t.episodes_per_update)))

    def _load_metrics(self) -> list[dict]:
        path = self.run_dir / METRICS_FILE
        if not path.is_file():
            return []
        rows = runio.read_csv(path)
        # Rows written after the last checkpoint belong to updates that will run again.
        return [r for r in rows if r.get("update", "").isdigit() and int(r["update"]) <= self.counters["update"]]

    def _jobs(self, n: int | None = None) -> list[tuple[str, int]]:
        n = int(self.t.episodes_per_update) if n is None else n
        scenes = self.rng.integers(len(self.specs), size=n)
        seeds = self.rng.integers(0, 2**31 - 1, size=n)
        return [(self.specs[int(i)], int(s)) for i, s in zip(scenes, seeds)]

    def write_run_config(self) -> None:
        """``config.yaml`` as the checkpoint stores it: with ``train.init`` and a null
        ``planner.history_max_nodes``, the cap the actor really has (the init model's), not null."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        stored = stored_config(self.cfg, as_policy(self.policy).module)
        runio.atomic_write_text(self.run_dir / "config.yaml", to_yaml(stored))

    def run(self) -> Path:
        console = Console(stderr=True)
        total = int(self.t.updates)
        start = int(self.counters["update"])
        self.write_run_config()
        warm_left = self._warmstart_left()
        warm_first = int(self.counters.get("warmstart_iteration", 0)) + 1 if warm_left else None
        record_command(self.run_dir, start + 1 if start < total else None, warm_first)
        stages = []
        if warm_left:
            stages.append(f"warm start iterations {warm_first}..{int(self.t.warmstart_iterations)} "
                          f"({self.t.warmstart_episodes} episodes each)")
        if start < total:
            stages.append(f"updates {start + 1}..{total} ({self.t.episodes_per_update} episodes each)")
        what = ", then ".join(stages) if stages else f"no update left ({start} of {total} done)"
        console.print(
            f"[bold]ncm train[/]: {what}, on {self.workers} worker(s), {len(self.specs)} training "
            f"scene(s), {self.cfg.robots} robots, sim={self.cfg.sim.name} -> {self.run_dir}"
        )
        if start >= total and not warm_left:
            console.print(f"nothing to do: {start} of {total} updates already done (raise train.updates"
                          f"{' or train.warmstart_iterations' if self.t.get('warmstart') is not None and not start else ''})")
            return self.run_dir
        cfg_container = OmegaConf.to_container(self.cfg, resolve=True)
        pool = RolloutPool(self.workers, self.cfg.get("executor"))  # absent from runs begun before it existed
        progress = Progress(
            TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
            TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(), TextColumn("{task.fields[info]}"),
            console=console, transient=False,
        )
        interrupted = False
        saved = start
        snapshot_every = int(self.t.get("snapshot_every") or 0)  # absent from runs begun before it
        try:
            with progress:
                if warm_left:
                    self._warmstart(pool, cfg_container, progress)
                if start < total:  # a warm start alone (train.updates=0) shows no PPO bars
                    updates_task = progress.add_task("updates", total=total, completed=start, info="")
                    episodes_task = progress.add_task("  episodes", total=int(self.t.episodes_per_update), info="")
                for update in range(start + 1, total + 1):
                    row = self._one_update(update, pool, cfg_container, progress, episodes_task)
                    progress.update(updates_task, advance=1, info=_short(row))
                    if update % int(self.t.save_every) == 0 or update == total:
                        save_checkpoint(self.run_dir, self.policy, self.critic, self.optimizer, self.rng,
                                        self.counters, self.cfg)
                        saved = update
                        # A checkpoint with a PPO update ends the warm start for good (_warmstart_left),
                        # so its buffer (about 190 MB at the default buffer length) is of no more use.
                        (self.run_dir / WARMSTART_STATE_FILE).unlink(missing_ok=True)
                        plots.training_curve(self.run_dir, self.rows, self.cfg, progress.console)
                    if snapshot_every > 0 and update % snapshot_every == 0:
                        # Model selection compares fixed snapshots, so they must outlive model.pt.
                        self.policy.save_model(self.run_dir / snapshot_name(update))
                    progress.console.print(_line(row))
        except BrokenProcessPool:
            interrupted = True  # the pool is unusable: end the surviving workers, do not wait
            warm = int(self.counters.get("warmstart_iteration", 0))
            during = (f"update {self.counters['update'] + 1}" if self.counters["update"] or not self._warmstart_left()
                      else f"warm-start iteration {warm + 1}")
            died = f"a rollout worker process died (killed, or out of memory?) during {during}"
            if saved == 0 and warm == 0:
                raise RunAborted(f"{died}; no update was saved yet: run the same command again with a new out=") from None
            held = f"update {saved}" if saved else f"warm-start iteration {warm}"
            raise RunAborted(
                f"{died}; the checkpoint holds {held}: continue with `ncm train resume={self.run_dir}`"
            ) from None
        except BaseException as exc:
            if not stop.is_interrupt(exc):
                raise
            interrupted = True
            console.print(
                f"interrupted after update {self.counters['update']}; continue with "
                f"`ncm train resume={self.run_dir}` (from the last checkpoint)"
            )
            raise KeyboardInterrupt from exc
        finally:
            pool.close(now=interrupted)
        record = METRICS_FILE if self.rows else WARMSTART_FILE  # a warm start alone writes no metrics.csv
        console.print(f"wrote {self.run_dir / record}, {self.run_dir / CHECKPOINT_FILE}, {self.run_dir / 'model.pt'}")
        return self.run_dir

    def _warmstart_left(self) -> int:
        if self.t.get("warmstart") is None or int(self.counters["update"]) > 0:
            return 0  # PPO has begun: the warm start is over, whatever its count says
        return max(0, int(self.t.warmstart_iterations) - int(self.counters.get("warmstart_iteration", 0)))

    def _warmstart(self, pool: RolloutPool, cfg_container: dict, progress) -> None:
        """DAgger iterations from ``train.warmstart`` (ncm_cli/train/imitation.py), each saved."""
        t = self.t
        teacher = teacher_config(self.cfg)
        optimizer = torch.optim.Adam(
            [{"params": list(self.actor.parameters()), "lr": float(t.warmstart_lr)},
             {"params": list(self.critic.parameters()), "lr": float(t.lr_critic)}],
            eps=float(t.adam_eps),
        )
        buffer = Buffer.empty()
        rows = runio.read_csv(self.run_dir / WARMSTART_FILE) if (self.run_dir / WARMSTART_FILE).is_file() else []
        done = int(self.counters.get("warmstart_iteration", 0))
        if done:
            kept, why_not = load_warmstart_state(self.run_dir, done, str(t.warmstart), optimizer)
            if kept is None:
                progress.console.print(f"[yellow]warning[/]: {why_not}: the warm start goes on from an empty "
                                       "buffer and a fresh imitation optimizer")
            else:
                buffer = kept
        rows = [r for r in rows if str(r.get("iteration", "")).isdigit() and int(r["iteration"]) <= done]
        total = int(t.warmstart_iterations)
        task = progress.add_task(f"warm start ({t.warmstart})", total=total, completed=done, info="")
        episodes_task = progress.add_task("  episodes", total=int(t.warmstart_episodes), info="")
        for iteration in range(done + 1, total + 1):
            t0 = time.perf_counter()
            progress.reset(episodes_task, total=int(t.warmstart_episodes))
            payload = weights_as_bytes(model_payload(self.actor))
            pairs = self._jobs(int(t.warmstart_episodes) // 2)
            jobs = [(cfg_container, payload, teacher, scene, seed, drives)
                    for scene, seed in pairs for drives in (True, False)]
            episodes = pool.map(labelled_episode, jobs, on_done=lambda ep: progress.update(episodes_task, advance=1))
            t1 = time.perf_counter()
            buffer.add(episodes, self.critic, self.settings.gamma, int(t.warmstart_buffer), self.settings.gamma_steps)
            stats = fit(self.actor, self.critic, optimizer, buffer, t, self.rng)
            t2 = time.perf_counter()
            self.counters["warmstart_iteration"] = iteration
            self.counters["env_steps"] += int(sum(ep.result["steps"] for ep in episodes))
            self.counters["wall_s"] += t2 - t0
            teach = [ep for ep in episodes if ep.teacher_drives]
            student = [ep for ep in episodes if not ep.teacher_drives]
            t_steps = _mean([ep.result["steps"] for ep in teach])
            s_steps = _mean([ep.result["steps"] for ep in student])
            row = {
                "iteration": iteration,
                "episodes": len(episodes),
                "decisions": int(sum(len(ep.graphs) for ep in episodes)),
                "buffer_decisions": len(buffer),
                "label_loss": _round(stats["label_loss"]),
                "agreement": _round(sum(ep.agreed for ep in episodes) / max(1, sum(ep.labelled for ep in episodes))),
                "v_loss": _round(stats["v_loss"]),
                "teacher_steps_mean": t_steps,
                "student_steps_mean": s_steps,
                "student_vs_teacher": round(s_steps / t_steps, 4) if t_steps > 0 else float("nan"),
                "teacher_coverage_mean": _mean([ep.result["coverage"] for ep in teach]),
                "student_coverage_mean": _mean([ep.result["coverage"] for ep in student]),
                "student_complete_frac": _mean([float(ep.terminal) for ep in student]),
                "rollout_s": round(t1 - t0, 3),
                "update_s": round(t2 - t1, 3),
                "wall_s": round(self.counters["wall_s"], 3),
            }
            rows.append(row)
            runio.write_csv(self.run_dir / WARMSTART_FILE, rows, WARMSTART_COLUMNS)
            with stop.deferred():  # a stop between the two writes would leave them an iteration apart
                save_checkpoint(self.run_dir, self.actor, self.critic, self.optimizer, self.rng, self.counters, self.cfg)
                save_warmstart_state(self.run_dir, iteration, buffer, optimizer, str(t.warmstart))
            stop.raise_if_requested()
            plots.warmstart_curve(self.run_dir, rows, self.cfg, progress.console, teacher=str(t.warmstart))
            progress.update(task, advance=1, info=f"student/teacher steps {row['student_vs_teacher']}")
            progress.console.print(
                f"warm start {iteration}/{total}: teacher {t_steps:.0f} steps, student {s_steps:.0f} "
                f"(x{row['student_vs_teacher']}), label loss {row['label_loss']:.4g}, agreement {row['agreement']:.3f}, "
                f"{row['decisions']} decisions, {row['rollout_s']:.0f}+{row['update_s']:.0f} s"
            )
        progress.remove_task(episodes_task)

    def _one_update(self, update: int, pool: RolloutPool, cfg_container: dict, progress, episodes_task) -> dict:
        t0 = time.perf_counter()
        progress.reset(episodes_task, total=int(self.t.episodes_per_update))
        payload = self.policy.payload()

        def done(ep):
            progress.update(episodes_task, advance=1, info=f"last: {ep.result['steps']} steps, cov {ep.result['coverage']:.2f}")

        episodes = pool.run(cfg_container, payload, self._jobs(), on_done=done)
        t1 = time.perf_counter()
        threads = self.t.learner_threads
        torch.set_num_threads(int(threads) if threads is not None else max(1, default_workers() // 2))
        data = RolloutBatch.from_episodes(
            episodes, self.critic, self.settings.gamma, self.settings.gae_lambda, self.policy, self.settings.gamma_steps,
            weight_power=self.settings.episode_weight_power,
        )
        stats = ppo_update(self.policy, self.critic, self.optimizer, data, self.settings, self.rng)
        t2 = time.perf_counter()
        steps = int(sum(ep.result["steps"] for ep in episodes))
        self.counters["update"] = update
        self.counters["env_steps"] += steps
        self.counters["episodes"] += len(episodes)
        self.counters["wall_s"] += t2 - t0
        row = {
            "update": update,
            "env_steps": self.counters["env_steps"],
            "episodes": self.counters["episodes"],
            "decisions": len(data),
            "rollout_s": round(t1 - t0, 3),
            "update_s": round(t2 - t1, 3),
            "steps_per_s": round(steps / max(t1 - t0, 1e-9), 2),
            "reward_mean": _mean([r for ep in episodes for r in ep.rewards]),
            "return_mean": _mean([float(ep.rewards.sum()) for ep in episodes]),
            "coverage_mean": _mean([ep.result["coverage"] for ep in episodes]),
            "episode_steps_mean": _mean([ep.result["steps"] for ep in episodes]),
            "complete_frac": _mean([float(ep.terminal) for ep in episodes]),
            **{k: _round(v) for k, v in stats.items()},
            "wall_s": round(self.counters["wall_s"], 3),
        }
        self.rows.append(row)
        runio.write_csv(self.run_dir / METRICS_FILE, self.rows, METRIC_COLUMNS)
        return row


def _mean(values) -> float:
    values = list(values)
    return round(float(np.mean(values)), 5) if values else float("nan")


def _round(value: float) -> float:
    return round(float(value), 6) if math.isfinite(value) else value


def _short(row: dict) -> str:
    return f"return {row['return_mean']:.2f}  cov {row['coverage_mean']:.3f}  {row['steps_per_s']:.0f} steps/s"


def _line(row: dict) -> str:
    keys = [
        ("update", "upd"), ("env_steps", "steps"), ("steps_per_s", "steps/s"), ("return_mean", "return"),
        ("reward_mean", "reward"), ("coverage_mean", "cov"), ("episode_steps_mean", "ep_len"),
        ("pg_loss", "pg"), ("v_loss", "v"), ("entropy", "ent"), ("approx_kl", "kl"), ("rollout_s", "roll_s"),
        ("update_s", "upd_s"),
    ]
    parts = []
    for key, label in keys:
        value = row.get(key)
        if isinstance(value, float):
            parts.append(f"{label} {value:.4g}")
        elif value is not None:
            parts.append(f"{label} {value}")
    return "  ".join(parts)


COMMANDS_FILE = "commands.yaml"


def record_command(run_dir: Path, first_update: int | None, first_warmstart_iteration: int | None = None) -> None:
    """Append this invocation to ``commands.yaml``: a run resumed with changed overrides (e.g. a
    new ``train.scenes``) keeps the exact sequence of commands that produced its model. The file
    is only ever appended to, so notes written into it by hand stay. ``first_update`` is None
    when the invocation runs no PPO update (a warm start alone, or nothing left to do);
    ``first_warmstart_iteration`` is recorded when it runs warm-start iterations."""
    import shlex

    import yaml

    argv = runio.COMMAND_LINE
    entry = {
        "command": shlex.join(argv) if argv else "(called from Python, not the ncm command line)",
        **({"first_warmstart_iteration": int(first_warmstart_iteration)} if first_warmstart_iteration is not None else {}),
        **({"first_update": int(first_update)} if first_update is not None else {}),
        "started_utc": utc_stamp(),
        # Another machine or package release can round differently (experiments/host.py).
        "host": host_label(),
        "packages": package_versions(),
    }
    runio.append_text(Path(run_dir) / COMMANDS_FILE, yaml.safe_dump([entry], sort_keys=False))


def apply_resume_overrides(stored: DictConfig, plain: list[str]) -> DictConfig:
    """``key=value`` overrides on a run's stored config. A misspelt key is an error, not a new
    key; a key that today's defaults have but the stored config predates (a setting added after
    the run began, e.g. ``episode.frontier_reachability``) may be set."""
    stored = copy.deepcopy(stored)
    OmegaConf.set_struct(stored, True)
    if not plain:
        return stored
    defaults = None
    absent = object()
    try:
        for item in plain:
            key = item.split("=", 1)[0]
            if OmegaConf.select(stored, key, default=absent) is absent:
                defaults = defaults if defaults is not None else compose(train_overrides([]))
                if OmegaConf.select(defaults, key, default=absent) is absent:
                    raise KeyError(key)
                with open_dict(stored):
                    OmegaConf.update(stored, key, OmegaConf.select(defaults, key), force_add=True)
        merged = OmegaConf.merge(stored, OmegaConf.from_dotlist(plain))
        data = OmegaConf.to_container(merged, resolve=True)
    except Exception as exc:
        raise NcmError(f"resume: cannot apply overrides {' '.join(plain)!r} ({type(exc).__name__})") from None
    # The values given, against their annotations in conf/ (the stored config as a whole may
    # predate keys of today's conf/, so only these keys are checked).
    check_values(data, [item.split("=", 1)[0] for item in plain])
    return merged


def train_cli(cfg: DictConfig | None, resume_dir: Path | None = None, overrides: list[str] | None = None) -> Path:
    """Train (``cfg``: composed with ``train_overrides``) or resume ``resume_dir`` (its stored
    config + ``overrides``, plain ``key=value`` only). Returns the run directory."""
    if resume_dir is not None:
        resume_dir = Path(resume_dir)
        payload = read_checkpoint(resume_dir)
        stored = checkpoint_config(payload, resume_dir / CHECKPOINT_FILE)
        plain = [o for o in (overrides or []) if "=" in o and not o.startswith(("resume=", "out=", "+", "~"))]
        stored = apply_resume_overrides(stored, plain)
        return Trainer(stored, resume_dir, payload).run()
    if cfg is None:
        raise NcmError("train_cli needs a config or a run dir to resume")
    run_dir = Path(cfg.out) if cfg.get("out") else runio.default_run_dir("train")
    if (run_dir / CHECKPOINT_FILE).exists():
        raise NcmError(f"{run_dir} already holds a training run; continue it with `ncm train resume={run_dir}`")
    return Trainer(cfg, run_dir).run()
