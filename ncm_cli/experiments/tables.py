"""``ncm table``: the paper's Tables 1-2 layout (a row per planner, a column per size bin) from
the episodes of one or more eval runs.

The README's tables gather planners that ran in separate sweeps (the classical planners in one,
the trained baselines once their models existed, another sweep on a second map set), so this
reads several ``episodes.csv`` files and puts every planner's episodes side by side. A cell is
the mean steps and, in brackets, the mean coverage over the planner's episodes in that column;
``[k/n]`` follows where only k of its n episodes ended ``complete`` (the rest stopped at the step
cap or ``stuck`` and count with their steps and coverage there). ``all`` is the mean over every
episode of the planner, so larger scenes weigh more. In each column the fewest steps among the
planners whose episodes all completed is bold: a planner that stopped early at low coverage
does not win a column by it.

A table holds one team size and one simulator, and an episode (scene, seed, planner) once: two
runs that both hold it would make the means depend on which runs were given, so that is an
error, as is a table with no episodes left after ``--scenes``.
"""

from __future__ import annotations

from collections import defaultdict
from fnmatch import fnmatch
from pathlib import Path

import numpy as np

from ncm_cli.errors import NcmError
from ncm_cli.experiments.compare import load_runs
from ncm_cli.experiments.keys import bin_sort_key

# The paper's row order and names; other planners (ncm-<variant>, users' planners) follow by label.
PAPER_NAMES = {
    "greedy": "Greedy",
    "voronoi": "VorSEG",
    "mtsp": "mTSP",
    "coscan": "CoScan",
    "ans-cen": "ANS-Cen",  # the planner labels of episodes.csv (planner_label), not config names
    "ans-decen": "ANS-DeCen",
    "ncm": "NeuralCoMapping",
}
ALL = "all"


def planner_sort_key(label: str) -> tuple:
    order = list(PAPER_NAMES)
    return (order.index(label), "") if label in PAPER_NAMES else (len(order), label)


def paper_table(run_dirs: list[Path], scenes: str | None = None) -> dict:
    """{"columns": [bin, ..., "all"], "robots", "sim", "rows": [{"planner", "name", "cells":
    {column: {"episodes", "steps", "coverage_pct", "complete"}}, "best": [columns]}]}.

    ``scenes``: keep only episodes whose scene spec (or name) matches this shell pattern."""
    episodes: dict[tuple, tuple[str, dict]] = {}
    for name, rows in load_runs(run_dirs):
        for row in rows:
            spec = str(row.get("scene_spec") or row["scene"])
            if scenes is not None and not (fnmatch(spec, scenes) or fnmatch(str(row["scene"]), scenes)):
                continue
            key = (spec, int(row["seed"]), str(row["planner"]), int(row["robots"]), str(row["sim"]))
            if key in episodes:
                raise NcmError(f"planner {key[2]} ran {spec} seed {key[1]} in both {episodes[key][0]} and {name}: "
                               "give each episode once (drop one run, or narrow with --scenes)")
            episodes[key] = (name, row)
    if not episodes:
        where = f" matching --scenes {scenes!r}" if scenes is not None else ""
        raise NcmError(f"no episodes{where} in {', '.join(str(d) for d in run_dirs)}")
    settings = sorted({(k[3], k[4]) for k in episodes})
    if len(settings) > 1:
        listed = ", ".join(f"{robots} robots on {sim}" for robots, sim in settings)
        raise NcmError(f"a table holds one team size and simulator; these runs mix {listed}")

    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for (_, _, planner, _, _), (_, row) in episodes.items():
        groups[(planner, str(row["size_bin"]))].append(row)
        groups[(planner, ALL)].append(row)
    columns = sorted({b for _, b in groups if b != ALL}, key=bin_sort_key) + [ALL]
    planners = sorted({p for p, _ in groups}, key=planner_sort_key)
    cells = {key: _cell(rows) for key, rows in groups.items()}
    best: dict[str, str | None] = {}
    for column in columns:
        finished = [(cells[(p, column)]["steps"], p) for p in planners
                    if (p, column) in cells and cells[(p, column)]["complete"] == cells[(p, column)]["episodes"]]
        best[column] = min(finished)[1] if finished else None
    return {
        "columns": columns,
        "robots": settings[0][0],
        "sim": settings[0][1],
        "episodes": len(episodes),
        "rows": [{"planner": p, "name": PAPER_NAMES.get(p, p),
                  "cells": {c: cells[(p, c)] for c in columns if (p, c) in cells},
                  "best": [c for c in columns if best[c] == p]} for p in planners],
    }


def _cell(rows: list[dict]) -> dict:
    return {
        "episodes": len(rows),
        "steps": float(np.mean([float(r["steps"]) for r in rows])),
        "coverage_pct": float(np.mean([float(r["coverage"]) for r in rows]) * 100.0),
        "complete": int(sum(r["done_reason"] == "complete" for r in rows)),
    }


def table_markdown(table: dict) -> str:
    columns = table["columns"]
    legend = (f"{table['robots']} robots, `sim={table['sim']}`, {table['episodes']} episodes: mean steps "
              "(mean coverage); [k/n]: k of n episodes ended `complete`; bold: fewest steps among "
              "the planners that completed every episode of the column.")
    lines = [legend, "",
             "| planner | " + " | ".join(columns) + " |", "|---|" + "---:|" * len(columns)]
    for row in table["rows"]:
        out = []
        for column in columns:
            cell = row["cells"].get(column)
            if cell is None:
                out.append("")
                continue
            steps = f"{cell['steps']:.1f}"
            if column in row["best"]:
                steps = f"**{steps}**"
            done = "" if cell["complete"] == cell["episodes"] else f" [{cell['complete']}/{cell['episodes']}]"
            out.append(f"{steps} ({cell['coverage_pct']:.1f} %){done}")
        lines.append(f"| {row['name']} | " + " | ".join(out) + " |")
    return "\n".join(lines) + "\n"
