"""ANS model files: the same two containers as NeuralCoMapping's (``ncm_cli.ncm.io``): a model
file (``ncm-model``) or a training checkpoint (``ncm-train``), with ``policy`` naming the network
(``ans_cen`` / ``ans_decen``; a file without the key holds the mGNN), ``arch`` its ``ANSArch``
and ``actor`` its weights. Errors for a missing, corrupt or foreign file are one line.
"""

from __future__ import annotations

from pathlib import Path

from ncm_cli.ans.model import ANSArch, ANSNet
from ncm_cli.errors import NcmError, first_line
from ncm_cli.ncm import io as ncm_io
from ncm_cli.ncm.io import FORMAT_VERSION, MODEL_FILE, MODEL_FORMAT, atomic_torch_save, cpu_state, read_payload

MODELS_DIR = Path(__file__).resolve().parent / "models"
POLICIES = ("ans_cen", "ans_decen")


def default_model(policy: str) -> Path:
    return MODELS_DIR / f"{policy}_default.pt"


def model_payload(policy: str, net: ANSNet) -> dict:
    return {
        "format": MODEL_FORMAT,
        "version": FORMAT_VERSION,
        "policy": policy,
        "arch": net.arch.to_dict(),
        "actor": cpu_state(net),
    }


def save_model(policy: str, net: ANSNet, path: Path) -> None:
    atomic_torch_save(model_payload(policy, net), Path(path))


def resolve_model_path(policy: str, checkpoint) -> Path:
    """``planner.checkpoint``: a file, a run dir (its model.pt), or null (the bundled model)."""
    if checkpoint is None or str(checkpoint) in ("", "null", "None"):
        path = default_model(policy)
        if not path.is_file():
            raise NcmError(
                f"no bundled {policy} model ({path} is missing); train one with `ncm train planner={policy}` "
                f"and pass planner.checkpoint=<run dir>/{MODEL_FILE}"
            )
        return path
    return ncm_io.resolve_model_path(checkpoint)  # a file or a run dir, as for planner=ncm


def net_from_payload(payload: dict, path: Path, policy: str) -> ANSNet:
    held = str(payload.get("policy", "ncm"))
    if held != policy:
        raise NcmError(f"checkpoint {path} holds a {held} model, not {policy} (planner={policy} needs one of its own)")
    if not isinstance(payload.get("arch"), dict) or not isinstance(payload.get("actor"), dict):
        raise NcmError(f"checkpoint {path} has no {policy} weights")
    try:
        arch = ANSArch.from_dict(payload["arch"])
    except (TypeError, KeyError, ValueError):
        raise NcmError(f"checkpoint {path} has an incompatible {policy} architecture record") from None
    net = ANSNet(arch)
    try:
        net.load_state_dict(payload["actor"])
    except (RuntimeError, KeyError, TypeError) as exc:
        raise NcmError(f"checkpoint {path} does not fit the {policy} network: {first_line(exc)}") from None
    return net.eval()


def load_net(policy: str, checkpoint) -> tuple[ANSNet, Path]:
    path = resolve_model_path(policy, checkpoint)
    return net_from_payload(read_payload(path), path, policy), path
