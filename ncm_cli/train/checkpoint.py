"""Training checkpoints: everything needed to continue a run exactly where it stopped.

``checkpoint.pt`` (format ``ncm-train``): the policy's model payload (arch + actor weights, the
part the planner loads; an ANS policy adds ``policy``), the privileged critic (empty for a
policy with its own critic head), optimiser, numpy and torch RNG states, counters and the
composed config as YAML. The functions take a policy (``ncm_cli.train.policy``) or a bare
NeuralCoMapping ``Actor``.
Written atomically (temporary file + os.replace) beside ``model.pt``, the actor alone.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf, open_dict

from ncm_cli.errors import NcmError, first_line
from ncm_cli.ncm.io import CHECKPOINT_FILE, MODEL_FILE, TRAIN_FORMAT, atomic_torch_save, cpu_state, read_payload
from ncm_cli.ncm.model import Actor
from ncm_cli.train.critic import Critic
from ncm_cli.train.policy import as_policy


def _on_cpu(value):
    """``value`` (nested dicts / lists of tensors) with every tensor on the CPU."""
    if torch.is_tensor(value):
        return value.detach().cpu()
    if isinstance(value, dict):
        return {k: _on_cpu(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_on_cpu(v) for v in value)
    return value


def stored_config(cfg: DictConfig, actor: Actor) -> DictConfig:
    """The config a resume rebuilds the actor from: ``planner.history_max_nodes`` null is
    replaced by the value the actor has (``train.init``'s model's, or a new model's default),
    so that the resumed run cannot pick another one."""
    if "planner" not in cfg or cfg.planner.get("history_max_nodes", 0) is not None:
        return cfg
    cfg = copy.deepcopy(cfg)
    with open_dict(cfg):
        cfg.planner.history_max_nodes = actor.arch.history_max_nodes
    return cfg


def save_checkpoint(run_dir: Path, actor, critic: Critic | None, optimizer: torch.optim.Optimizer,
                    rng: np.random.Generator, counters: dict, cfg: DictConfig) -> Path:
    path = Path(run_dir) / CHECKPOINT_FILE
    policy = as_policy(actor)
    # CPU tensors whatever train.device was: a checkpoint loads on any machine.
    payload = {
        **policy.payload(),  # format, version, arch, actor (+ sinkhorn_iters / policy)
        "format": TRAIN_FORMAT,
        "critic": cpu_state(critic) if critic is not None else {},
        "optimizer": _on_cpu(optimizer.state_dict()),
        "rng_numpy": rng.bit_generator.state,
        "rng_torch": torch.get_rng_state(),
        "counters": dict(counters),
        "config": OmegaConf.to_yaml(stored_config(cfg, policy.module), resolve=True),
    }
    atomic_torch_save(payload, path)
    policy.save_model(Path(run_dir) / MODEL_FILE)
    return path


def snapshot_name(update: int) -> str:
    """The file of the actor after ``update`` (``train.snapshot_every``), beside ``model.pt``."""
    return f"model_u{int(update)}.pt"


def read_checkpoint(run_dir: Path) -> dict:
    """The payload of ``<run_dir>/checkpoint.pt``, checked to be a training checkpoint."""
    path = Path(run_dir) / CHECKPOINT_FILE
    if not Path(run_dir).is_dir():
        raise NcmError(f"resume: {run_dir} is not a folder")
    if not path.is_file():
        raise NcmError(f"resume: {run_dir} has no {CHECKPOINT_FILE} (not an ncm train run, or none saved yet)")
    payload = read_payload(path, "checkpoint")
    needed = ("arch", "actor", "critic", "optimizer", "rng_numpy", "rng_torch", "counters", "config")
    if payload.get("format") != TRAIN_FORMAT or any(k not in payload for k in needed):
        raise NcmError(f"checkpoint {path} is not a complete training checkpoint (a model file cannot be resumed)")
    return payload


def checkpoint_config(payload: dict, path: Path) -> DictConfig:
    try:
        cfg = OmegaConf.create(payload["config"])
    except Exception as exc:
        raise NcmError(f"checkpoint {path} holds an unreadable config ({type(exc).__name__})") from None
    if not isinstance(cfg, DictConfig) or "train" not in cfg or "planner" not in cfg:
        raise NcmError(f"checkpoint {path} holds no training config")
    return cfg


def load_init_critic(payload: dict, path: Path, critic: Critic) -> None:
    """``train.init``: a training checkpoint (``payload``, read from ``path``) starts the critic too,
    so that the first updates of a fine-tune are not driven by a random value function; a model
    file has no critic. Its optimiser state is not taken; the new run starts its own from the config."""
    if payload.get("format") != TRAIN_FORMAT or "critic" not in payload:
        return
    try:
        critic.load_state_dict(payload["critic"])
    except (RuntimeError, KeyError, TypeError) as exc:
        raise NcmError(f"train.init={path}: its critic does not fit the train.critic_* settings: {first_line(exc)}") from None


def restore(payload: dict, path: Path, actor, critic: Critic | None, optimizer: torch.optim.Optimizer,
            rng: np.random.Generator) -> dict:
    """Load the states into the given objects (``actor``: a policy or a NeuralCoMapping ``Actor``;
    ``critic`` None for a policy with its own); the counters."""
    as_policy(actor).load_state(payload, path)
    try:
        if critic is not None:
            critic.load_state_dict(payload["critic"])
        # The saved state carries the old run's hyper-parameters; the optimizer was built from the
        # config, the source of parameters, so a resume with e.g. `train.lr_actor=...` keeps them.
        configured = [{key: group[key] for key in ("lr", "eps")} for group in optimizer.param_groups]
        optimizer.load_state_dict(payload["optimizer"])
        for group, settings in zip(optimizer.param_groups, configured):
            group.update(settings)
        rng.bit_generator.state = payload["rng_numpy"]
        torch.set_rng_state(payload["rng_torch"])
    except (RuntimeError, KeyError, TypeError, ValueError) as exc:
        raise NcmError(f"checkpoint {path} cannot be restored: {first_line(exc)}") from None
    return dict(payload["counters"])
