"""Weight averaging of NeuralCoMapping actors (`ncm average`): a uniform model soup.

PPO fine-tunes started from one parent with a small learning rate and a KL stop move its weights
a short way each, and on 2 cores their steps are dominated by sampling noise (the measurement:
docs/design.md, "Averages of fine-tunes"). Averaging such fine-tunes keeps what they share and
divides what is noise by the square root of their number, without another rollout (Wortsman et
al., "Model soups", ICML 2022; Izmailov et al., "Averaging weights leads to wider optima", UAI
2018). The network has no batch statistics (LayerNorm), so the average needs no recalibration.

Averaging models that do not share a parent gives a network that is no one's; the command cannot
check lineage, only that the architectures, graph inputs and weight shapes agree.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import torch

from ncm_cli.errors import NcmError
from ncm_cli.ncm.io import FORMAT_VERSION, MODEL_FORMAT, atomic_torch_save, read_payload


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _actor_part(path: Path) -> dict:
    if path.is_dir():
        raise NcmError(f"model {path} is a folder; name its model.pt or checkpoint.pt")
    payload = read_payload(path, "model")
    if payload.get("policy", "ncm") != "ncm":
        raise NcmError(f"ncm average averages NeuralCoMapping models; {path} holds a {payload['policy']} model")
    if not isinstance(payload.get("arch"), dict) or not isinstance(payload.get("actor"), dict):
        raise NcmError(f"model {path} has no actor weights")
    for name, value in payload["actor"].items():
        if not isinstance(value, torch.Tensor) or not value.is_floating_point():
            raise NcmError(f"model {path} has a non-float weight {name}; it cannot be averaged")
    return payload


def _mismatch(payload: dict, reference: dict) -> str | None:
    """What keeps ``payload``'s actor from being averaged with (or compared to) ``reference``'s."""
    if payload["arch"] != reference["arch"]:
        keys = set(payload["arch"]) | set(reference["arch"])
        return "planner." + ", planner.".join(sorted(k for k in keys if payload["arch"].get(k) != reference["arch"].get(k)))
    if payload.get("sinkhorn_iters") != reference.get("sinkhorn_iters"):
        return f"sinkhorn_iters ({payload.get('sinkhorn_iters')} against {reference.get('sinkhorn_iters')})"
    state, base = payload["actor"], reference["actor"]
    if set(state) != set(base) or any(state[k].shape != base[k].shape or state[k].dtype != base[k].dtype for k in base):
        return "its weights (names, shapes or types)"
    return None


def average_payload(paths: list[Path]) -> dict:
    """A model file's payload whose actor weights are the mean of the given models' (model files
    or training checkpoints, their actor part), with the sources recorded under ``averaged_from``."""
    paths = [Path(p) for p in paths]
    if len(paths) < 2:
        raise NcmError("ncm average needs at least two models")
    digests = [file_sha256(p) if p.is_file() else None for p in paths]
    copies = [p for p, d in zip(paths, digests) if d is not None and digests.count(d) > 1]
    if copies:  # the same path twice, or a copy: a uniform average would weigh that model double
        raise NcmError(f"ncm average: {copies[0]} and {copies[1]} hold the same bytes; give each model once")
    first_path, first = paths[0], _actor_part(paths[0])
    total = {name: value.to(torch.float64) for name, value in first["actor"].items()}
    for path in paths[1:]:
        payload = _actor_part(path)
        differs = _mismatch(payload, first)
        if differs:
            raise NcmError(f"model {path} differs from {first_path} in {differs}: "
                           "only models of one architecture and graph inputs can be averaged")
        for name, value in payload["actor"].items():
            total[name] += value.to(torch.float64)
    actor = {name: (total[name] / len(paths)).to(first["actor"][name].dtype) for name in total}
    return {
        "format": MODEL_FORMAT,
        "version": FORMAT_VERSION,
        "arch": dict(first["arch"]),
        "sinkhorn_iters": first.get("sinkhorn_iters"),
        "actor": actor,
        "averaged_from": [{"path": str(p), "sha256": d} for p, d in zip(paths, digests)],
    }


def steps_from_parent(paths: list[Path], parent: Path) -> dict:
    """How far, and how alike, each model moved from ``parent``: the L2 norm of its weights minus
    the parent's, and the cosine between every two such steps (near 0: unrelated directions, what
    noise-dominated fine-tunes give; near 1: one shared direction). The parent's weight norm sets
    the scale."""
    reference = _actor_part(Path(parent))
    names = sorted(reference["actor"])

    def flat(state: dict) -> torch.Tensor:
        return torch.cat([state[name].to(torch.float64).flatten() for name in names])

    base = flat(reference["actor"])
    steps = []
    for path in paths:
        payload = _actor_part(Path(path))
        differs = _mismatch(payload, reference)
        if differs:
            raise NcmError(f"model {path} is not of the architecture of --parent {parent} (it differs in {differs})")
        steps.append(flat(payload["actor"]) - base)
    norms = [float(step.norm()) for step in steps]
    cosine = [[float(torch.dot(a, b)) / (na * nb) if na > 0 and nb > 0 else 0.0 for b, nb in zip(steps, norms)]
              for a, na in zip(steps, norms)]
    return {"parent_norm": float(base.norm()), "step_norm": norms, "cosine": cosine}


def average_models(paths: list[Path], out: Path, parent: Path | None = None) -> dict:
    """Write the uniform average of ``paths`` to ``out`` (atomically); returns its payload.
    ``parent`` is only guarded: ``out`` may overwrite neither it nor an input."""
    out = Path(out)
    if out.is_dir():
        raise NcmError(f"--out {out} is a folder; name the model file to write")
    if out.resolve() in {Path(p).resolve() for p in paths}:
        raise NcmError(f"--out {out} is one of the models to average; write the average elsewhere")
    if parent is not None and out.resolve() == Path(parent).resolve():
        raise NcmError(f"--out {out} is the --parent; write the average elsewhere")
    payload = average_payload(paths)
    try:
        atomic_torch_save(payload, out)
    except OSError as exc:  # a file where a folder belongs, no permission, a full disk
        raise NcmError(f"cannot write {out}: {exc.strerror or exc}") from None
    return payload
