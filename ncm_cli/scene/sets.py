"""Scene sets for sweeps: a directory, a glob, a comma list, or ``procedural:<bins>:<seeds>``."""

from __future__ import annotations

import glob as globlib
from pathlib import Path

from ncm_cli.errors import NcmError
from ncm_cli.scene.bins import all_bins
from ncm_cli.scene.mesh import MESH_SUFFIXES
from ncm_cli.scene.rosmap import read_map_yaml

MAP_SUFFIXES = (".yaml", ".yml")
_GLOB_CHARS = set("*?[")


def resolve_scene_set(spec: str, cfg=None) -> list[str]:
    """Scene specs (procedural specs and file paths) that ``spec`` names, in a stable order.

    * ``procedural:small,middle:0-4`` -> every bin x seed (seeds ``a-b`` inclusive or ``1,5,9``);
    * a directory -> its ROS map YAMLs (files with an ``image`` key) and meshes, sorted by name;
    * a glob (``maps/*.yaml``) -> the matching map and mesh files, sorted;
    * a comma list of any of those (and single scene specs), duplicates dropped.

    ``cfg`` (the full config or its ``procedural`` section) supplies the valid bins; without it the
    paper's bins are the valid ones.
    """
    spec = str(spec).strip()
    if not spec:
        raise NcmError("empty scene set: give a directory, a glob, a comma list or procedural:<bins>:<seeds>")
    if spec.startswith("procedural:"):
        out = _procedural_set(spec, _valid_bins(cfg))
    else:
        out = []
        for item in (s.strip() for s in spec.split(",")):
            if item:
                out.extend(_expand(item, _valid_bins(cfg)))
    unique = list(dict.fromkeys(out))
    if not unique:
        raise NcmError(f"scene set '{spec}' is empty (no map .yaml or mesh files found)")
    return unique


def _valid_bins(cfg) -> list[str]:
    if cfg is None:
        return all_bins()
    proc = cfg.procedural if "procedural" in cfg else cfg
    return [str(b) for b in proc.bins]


def _procedural_set(spec: str, valid: list[str]) -> list[str]:
    parts = spec.split(":")
    if len(parts) != 3:
        raise NcmError(f"bad procedural scene set '{spec}': write procedural:<bins>:<seeds>, e.g. procedural:small,middle:0-4")
    bins = [b.strip() for b in parts[1].split(",") if b.strip()]
    for b in bins:
        if b not in valid:
            raise NcmError(f"unknown size bin '{b}' in '{spec}'; valid bins: {', '.join(valid)}")
    seeds = _seeds(parts[2], spec)
    return [f"procedural:{b}:{s}" for b in bins for s in seeds]


def _seeds(text: str, spec: str) -> list[int]:
    out: list[int] = []
    for tok in (t.strip() for t in text.split(",")):
        if not tok:
            continue
        lo, dash, hi = tok.partition("-")
        if not lo.isdigit() or (dash and not hi.isdigit()):
            raise NcmError(f"bad seeds '{text}' in '{spec}': write a-b (inclusive) or a comma list of integers")
        a, b = int(lo), int(hi) if dash else int(lo)
        if b < a:
            raise NcmError(f"bad seed range '{tok}' in '{spec}': the end is below the start")
        out.extend(range(a, b + 1))
    return out


def _expand(item: str, valid: list[str]) -> list[str]:
    if item.startswith("procedural:"):
        return _procedural_set(item, valid)
    path = Path(item).expanduser()
    if path.is_dir():
        found = []
        for p in sorted(path.iterdir()):
            if p.is_file() and (p.suffix.lower() in MESH_SUFFIXES or (p.suffix.lower() in MAP_SUFFIXES and _is_map(p))):
                found.append(str(p))
        return found
    if _GLOB_CHARS & set(item):
        return [
            p for p in sorted(globlib.glob(str(path), recursive=True))
            if Path(p).is_file() and Path(p).suffix.lower() in MAP_SUFFIXES + MESH_SUFFIXES
        ]
    if path.is_file():
        if path.suffix.lower() not in MAP_SUFFIXES + MESH_SUFFIXES:
            raise NcmError(f"'{item}' is neither a ROS map .yaml nor a mesh ({', '.join(MESH_SUFFIXES)})")
        return [str(path)]
    raise NcmError(f"scene '{item}' not found (a file, a directory, a glob or procedural:<bins>:<seeds>)")


def _is_map(path: Path) -> bool:
    try:
        meta = read_map_yaml(path)
    except NcmError:
        return False
    return "image" in meta
