"""Compose the run configuration from ``conf/`` with Hydra, and turn it into typed specs.

Configs are the single source of parameters: modules receive either a typed spec built
here or the relevant ``DictConfig`` section, never hard-coded numbers.
"""

from __future__ import annotations

import functools
import re

from omegaconf import DictConfig, OmegaConf

from ncm_cli.config_location import config_dir  # noqa: F401 (re-exported: config.config_dir)
from ncm_cli.errors import NcmError
from ncm_cli.types import CameraSpec, MotionSpec, RobotSpec


def group_choices(group: str) -> list[str]:
    folder = config_dir() / group
    return sorted(p.stem for p in folder.glob("*.yaml") if not p.stem.startswith("_")) if folder.is_dir() else []


def compose(overrides: list[str] | None = None, config_name: str = "config") -> DictConfig:
    """Compose ``config_name`` plus Hydra overrides; bad overrides raise a one-line NcmError.

    The result is checked against the annotations of conf/ (ncm_cli/config_schema.py): a value
    of the wrong type or out of range, or an unknown key, is refused here, before any command
    starts a worker or writes a file."""
    from ncm_cli import config_schema

    cfg, choices = _compose_with_choices(overrides, config_name)
    _check_switches(cfg, overrides or [], config_name)
    config_schema.check(cfg, choices, config_name)
    return cfg


def override_key(item: str) -> str:
    """The key of a Hydra override (``+a.b=1``, ``~a.b``, ``a.b=1``): ``a.b``."""
    return item.partition("=")[0].lstrip("+~")


def _check_switches(cfg: DictConfig, overrides: list[str], config_name: str) -> None:
    """A word given to a true/false key (``planner.history=flase``) is bad input: the code's
    ``bool(...)`` would read any word as true."""
    groups = set(_groups())
    words, group_choices_given = [], []
    for item in overrides:
        key, sep = override_key(item), "=" in item
        if key in groups:
            group_choices_given.append(item)
        elif sep and isinstance(OmegaConf.select(cfg, key, default=None), str):
            words.append(key)
    if not words:
        return
    defaults = _defaults(tuple(group_choices_given), config_name)
    for key in words:
        if isinstance(OmegaConf.select(defaults, key, default=None), bool):
            raise NcmError(f"{key} takes true or false, got {OmegaConf.select(cfg, key)!r}")


@functools.lru_cache(maxsize=16)
def _defaults(group_choices_given: tuple[str, ...], config_name: str) -> DictConfig:
    """The config with only these group choices: the types the keys were written with. Cached,
    and only read: every path or name given on a command line would otherwise compose twice."""
    return _compose(list(group_choices_given), config_name)


def _compose(overrides: list[str] | None, config_name: str) -> DictConfig:
    return _compose_with_choices(overrides, config_name)[0]


def _compose_with_choices(overrides: list[str] | None, config_name: str) -> tuple[DictConfig, dict]:
    """The composed config and the option Hydra chose for each config group (``planner: coscan``)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf import open_dict
    from omegaconf.errors import OmegaConfBaseException

    overrides = [_quote_string_value(item) for item in (overrides or [])]
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(config_dir()), version_base=None):
            cfg = hydra_compose(config_name=config_name, overrides=overrides, return_hydra_config=True)
    except (HydraException, OmegaConfBaseException, ValueError) as exc:
        raise NcmError(_one_line_hydra_error(str(exc), overrides)) from None
    finally:
        GlobalHydra.instance().clear()
    choices = dict(OmegaConf.to_container(cfg.hydra.runtime.choices))
    with open_dict(cfg):
        del cfg["hydra"]
    OmegaConf.set_readonly(cfg, False)
    OmegaConf.set_struct(cfg, True)
    return cfg, {group: option for group, option in choices.items() if not group.startswith("hydra/")}


def _quote_string_value(item: str) -> str:
    """``scenes=a.yaml,b.yaml`` means one string to ncm, not a Hydra multirun sweep, and a glob
    such as ``scenes=maps/office_[gi].yaml`` is a path, not a Hydra list: both are quoted."""
    key, sep, value = item.partition("=")
    if not sep or not any(ch in value for ch in ",[]") or value[:1] in "[{'\"" or key.lstrip("+~") in _groups():
        return item
    return f"{key}='{value}'"


def _one_line_hydra_error(message: str, overrides: list[str]) -> str:
    missing_group = re.search(r"Could not find '([\w/]+)/([^']+)'", message)
    if missing_group:
        group, choice = missing_group.groups()
        valid = ", ".join(group_choices(group)) or "none"
        return f"unknown {group} '{choice}'; valid choices: {valid}"
    missing_key = re.search(r"Could not override '([^']+)'", message) or re.search(
        r"Key '([^']+)' (?:is not in struct|not in)", message
    )
    if missing_key:
        key = missing_key.group(1)
        top = key.split(".")[0]
        hint = f"; config groups: {', '.join(_groups())}" if top in _groups() else ""
        return _unknown_key(key, overrides, hint)
    if "mismatched input" in message or "no viable alternative" in message or "token recognition" in message:
        return f"cannot parse overrides {' '.join(overrides)!r}: write them as key=value"
    first = next((line.strip() for line in message.splitlines() if line.strip()), message)
    return f"bad config: {first}"


def _unknown_key(key: str, overrides: list[str], hint: str = "") -> str:
    """The one line for an unknown key, naming the nearest keys of the groups chosen (or of any
    option, where those cannot be composed)."""
    from ncm_cli import config_schema

    groups = set(_groups())
    chosen = tuple(item for item in overrides if override_key(item) in groups and "=" in item)
    try:
        valid = config_schema.leaf_paths_of(_defaults(chosen, "config"))
    except NcmError:
        valid = config_schema.all_paths()
    return config_schema.unknown_key_message(key, valid, hint)


def _groups() -> list[str]:
    return sorted(p.name for p in config_dir().iterdir() if p.is_dir())


def with_group(cfg: DictConfig, group: str, choice: str) -> DictConfig:
    """A copy of ``cfg`` with one config group swapped for another choice (other keys kept)."""
    swapped = compose([f"{group}={choice}"])[group]
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    out[group] = swapped
    OmegaConf.set_struct(out, True)
    return out


def with_values(cfg: DictConfig, **updates) -> DictConfig:
    """A copy of ``cfg`` with some values changed (keys must exist)."""
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    OmegaConf.set_struct(out, True)
    return OmegaConf.merge(out, updates)


def robot_spec(cfg: DictConfig) -> RobotSpec:
    r = cfg.robot
    return RobotSpec(
        radius=float(r.radius),
        height=float(r.height),
        camera=CameraSpec(**OmegaConf.to_container(r.camera)),
        motion=MotionSpec(**OmegaConf.to_container(r.motion)),
    )


def to_yaml(cfg: DictConfig) -> str:
    return OmegaConf.to_yaml(cfg, resolve=True)
