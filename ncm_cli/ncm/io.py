"""Model files: save atomically, load with one-line errors for missing, corrupt or
incompatible files.

Two formats share the actor part: a model file (``ncm-model``: arch + actor weights, what the
planner needs) and a training checkpoint (``ncm-train``: also critic, optimiser, RNG states,
counters and the composed config; see ncm_cli/train/checkpoint.py). The planner loads either.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import torch

from ncm_cli.errors import NcmError, first_line
from ncm_cli.experiments.runio import atomic_write
from ncm_cli.ncm.model import Actor, Arch

MODEL_FORMAT = "ncm-model"
TRAIN_FORMAT = "ncm-train"
FORMAT_VERSION = 1
MODELS_DIR = Path(__file__).resolve().parent / "models"
DEFAULT_MODEL = MODELS_DIR / "ncm_default.pt"
BUNDLED_PREFIX = "bundled:"  # planner.checkpoint=bundled:<name>: MODELS_DIR/<name>.pt (works from any directory)
MODEL_FILE = "model.pt"  # inside a `ncm train` run dir
CHECKPOINT_FILE = "checkpoint.pt"

def atomic_torch_save(payload: dict, path: Path) -> None:
    """torch.save through a temporary file + os.replace: never half a file."""
    atomic_write(path, lambda handle: torch.save(payload, handle), binary=True)


def read_payload(path: Path, what: str = "checkpoint") -> dict:
    """The dict in a torch file (tensors, numbers, strings only: loaded with weights_only)."""
    path = Path(path)
    if not path.is_file():
        raise NcmError(f"{what} {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for truncated / foreign files
        raise NcmError(f"{what} {path} is corrupt or not a torch file ({type(exc).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") not in (MODEL_FORMAT, TRAIN_FORMAT):
        raise NcmError(f"{what} {path} is not an ncm model or training checkpoint")
    if payload.get("version") != FORMAT_VERSION:
        raise NcmError(f"{what} {path} has format version {payload.get('version')!r}; this ncm reads {FORMAT_VERSION}")
    return payload


def cpu_state(module: torch.nn.Module) -> dict:
    """``state_dict`` as CPU tensors: a learner on a GPU (``train.device``) writes files that load
    anywhere, and rollout workers (CPU only) receive weights they can read."""
    return {k: v.detach().cpu() for k, v in module.state_dict().items()}


def model_payload(actor: Actor) -> dict:
    return {
        "format": MODEL_FORMAT,
        "version": FORMAT_VERSION,
        "arch": actor.arch.to_dict(),
        "sinkhorn_iters": actor.sinkhorn_iters,
        "actor": cpu_state(actor),
    }


def save_model(actor: Actor, path: Path) -> None:
    atomic_torch_save(model_payload(actor), path)


def resolve_model_path(checkpoint) -> Path:
    """``planner.checkpoint``: a file, a run dir (its model.pt), ``bundled:<name>`` (a model
    shipped in ncm_cli/ncm/models/), or null (the bundled default model)."""
    if str(checkpoint).startswith(BUNDLED_PREFIX):
        name = str(checkpoint)[len(BUNDLED_PREFIX):]
        path = MODELS_DIR / f"{name}.pt"
        if not name or "/" in name or not path.is_file():
            shipped = ", ".join(sorted(p.stem for p in MODELS_DIR.glob("*.pt"))) or "none"
            raise NcmError(f"planner.checkpoint={checkpoint}: no bundled model of that name (bundled: {shipped})")
        return path
    if checkpoint is None or str(checkpoint) in ("", "null", "None"):
        if not DEFAULT_MODEL.is_file():
            raise NcmError(
                f"no bundled NeuralCoMapping model ({DEFAULT_MODEL} is missing); train one with "
                f"`ncm train` and pass planner.checkpoint=<run dir>/{MODEL_FILE}"
            )
        return DEFAULT_MODEL
    path = Path(str(checkpoint)).expanduser()
    if path.is_dir():
        for name in (MODEL_FILE, CHECKPOINT_FILE):
            if (path / name).is_file():
                return path / name
        raise NcmError(f"planner.checkpoint={path} is a folder without {MODEL_FILE} or {CHECKPOINT_FILE}")
    return path


def check_arch(saved: dict, wanted: Arch, path: Path) -> Arch:
    """The saved architecture, if the configuration asks for the same one.

    One field may differ: ``dist_clip`` may be raised above the value the model was trained with.
    The distance embedding is a ReLU MLP of the normalised distance, defined for any distance, so a
    wider clip lets it tell apart distances the trained clip made equal (piecewise linearly past the
    trained range); it changes no weight. A lower clip would cut into the trained range: refused.

    ``history_max_nodes`` null in the config (None in ``wanted``) takes the model's value (files
    saved before the field existed: 0, unbounded); a number must be the model's."""
    try:
        arch = Arch.from_dict(saved)
    except (TypeError, KeyError, ValueError):
        raise NcmError(f"checkpoint {path} has an incompatible architecture record") from None
    if wanted.dist_clip > arch.dist_clip:
        arch = replace(arch, dist_clip=wanted.dist_clip)
    if wanted.history_max_nodes is None:
        wanted = replace(wanted, history_max_nodes=arch.history_max_nodes)
    mine = wanted.to_dict()
    theirs = arch.to_dict()
    for key in mine:  # Arch fields are named after their planner.* config keys
        if mine[key] != theirs[key]:
            raise NcmError(
                f"checkpoint {path} was trained with planner.{key}={theirs[key]}, but the config has "
                f"planner.{key}={mine[key]} (pass a matching planner.checkpoint or drop the override)"
            )
    return arch


def load_actor_state(actor: Actor, state: dict, path: Path) -> None:
    try:
        actor.load_state_dict(state)
    except (RuntimeError, KeyError, TypeError) as exc:
        raise NcmError(f"checkpoint {path} does not fit the model: {first_line(exc)}") from None


def load_actor(path: Path, wanted: Arch, sinkhorn_iters: int, dustbin_init: float) -> Actor:
    """An actor from a model file or a training checkpoint, checked against ``wanted``."""
    return actor_from_payload(read_payload(path), path, wanted, sinkhorn_iters, dustbin_init)


def actor_from_payload(payload: dict, path: Path, wanted: Arch, sinkhorn_iters: int, dustbin_init: float) -> Actor:
    """``load_actor`` on a payload already read (``read_payload``) from ``path``."""
    if not isinstance(payload.get("arch"), dict) or not isinstance(payload.get("actor"), dict):
        raise NcmError(f"checkpoint {path} has no actor weights")
    arch = check_arch(payload["arch"], wanted, path)
    actor = Actor(arch, sinkhorn_iters, dustbin_init)
    load_actor_state(actor, payload["actor"], path)
    actor.eval()
    return actor
