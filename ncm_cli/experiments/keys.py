"""How the rows of an eval run (episodes.csv) are keyed and ordered: the job a row is, and the
order of the size bins in tables, figures and comparisons."""

from __future__ import annotations

BIN_ORDER = ["small", "middle", "large", "mp3d-small", "mp3d-middle", "mp3d-large"]


def bin_sort_key(size_bin: str) -> tuple:
    """The paper's bin order, then any other bin by name (tables, figures and comparisons)."""
    return (BIN_ORDER.index(size_bin) if size_bin in BIN_ORDER else len(BIN_ORDER), size_bin)


def job_key(row: dict) -> tuple[str, str, int]:
    return str(row["scene_spec"]), str(row["planner"]), int(row["seed"])
