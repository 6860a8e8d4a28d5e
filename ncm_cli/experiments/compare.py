"""``ncm compare``: planners of one or more eval runs against a baseline, on paired episodes.

A model is selected, and a table row is judged, by its steps relative to CoScan's on the *same*
episodes (scene, seed, team size, simulator). Candidates often come from separate runs (one run
per training snapshot, the baseline run once), so this reads several ``episodes.csv`` files,
pairs every candidate episode with the baseline's, and reports per size bin:

- ``ratio``: the candidate's mean steps / the baseline's mean steps over the paired episodes
  (the model card's selection score is the mean of these ratios over the bins);
- ``coverage_gap_pt``: mean coverage % minus the baseline's (the tables' completion check);
- ``tail``: mean steps after 95 % coverage (``steps - steps_to_95``), where the learned planner
  has lost most of its steps;
- ``complete``: episodes ending with the map complete;
- ``stall_max``: the longest stall of any episode (``longest_stall_steps``: steps gaining less than
  0.1 point of coverage), and ``goal_switches``: robots per plan whose unreached goal moved, so
  that a livelock shows even where a mean of steps hides it (None for runs made before them);

and the same over all paired episodes (``all``: its ratio is of the overall means, so large
maps weigh more, as in a table of mean steps over a map set).

``score_se`` is a bootstrap standard error of the score (episodes resampled in pairs within each
bin, a fixed generator seed so the figure repeats): with five scenes a bin it is about 0.03.
Two candidates are compared by their difference (``differences``: each candidate after the
first minus the first, on the episodes both share), whose bootstrap resamples the episodes of both
together, so that what a scene does to both alike cancels. (On the model card's selection set
that turned out no tighter than the scores' own errors: the noise there is the policies'.)
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from ncm_cli.errors import NcmError
from ncm_cli.experiments import runio
from ncm_cli.experiments.evaluate import mean_goal_switches, stall_max
from ncm_cli.experiments.keys import bin_sort_key

BOOTSTRAP_SAMPLES = 2000
_BOOTSTRAP_SEED = 20221201


def episode_key(row: dict) -> tuple:
    """What makes two rows the same episode for different planners."""
    return (str(row.get("scene_spec") or row["scene"]), int(row["seed"]), int(row["robots"]), str(row["sim"]))


def load_runs(run_dirs: list[Path]) -> list[tuple[str, list[dict]]]:
    """(run name, rows) per run directory; one clear error for a directory without episodes."""
    runs = []
    names = [Path(d).name for d in run_dirs]
    for d, name in zip(run_dirs, names):
        path = Path(d) / "episodes.csv"
        if not path.is_file():
            raise NcmError(f"{d} holds no episodes.csv (give the directory of an ncm eval run)")
        rows = runio.read_csv(path)
        for column in ("scene", "seed", "robots", "sim", "planner", "size_bin", "steps", "coverage", "done_reason"):
            if rows and column not in rows[0]:
                raise NcmError(f"{path} has no '{column}' column: not an ncm eval episodes.csv")
        # Two runs of the same name (runs/a/x, runs/b/x) stay apart by their full path.
        runs.append((name if names.count(name) == 1 else str(d), rows))
    return runs


def compare_runs(run_dirs: list[Path], baseline: str = "coscan") -> dict:
    """Every (run, planner) other than ``baseline`` against the baseline's episodes.

    The baseline's rows come from the runs in the order given; an episode the baseline ran in
    several runs keeps the first (the same seed gives the same episode on one install)."""
    runs = load_runs(run_dirs)
    base: dict[tuple, dict] = {}
    for _, rows in runs:
        for row in rows:
            if row["planner"] == baseline:
                base.setdefault(episode_key(row), row)
    if not base:
        raise NcmError(f"no run among {', '.join(str(d) for d in run_dirs)} holds episodes of the baseline "
                       f"planner '{baseline}' (pass --baseline, or add a run that has them)")
    candidates: dict[str, list[dict]] = defaultdict(list)
    for name, rows in runs:
        for row in rows:
            if row["planner"] != baseline:
                candidates[f"{name}/{row['planner']}"].append(row)
    if not candidates:
        raise NcmError(f"the runs hold only '{baseline}' episodes: nothing to compare with it")
    out = {"baseline": baseline, "candidates": [], "differences": []}
    for label, rows in candidates.items():
        out["candidates"].append(_compare_one(label, rows, base))
    labels = list(candidates)
    for label in labels[1:]:
        out["differences"].append(_difference(label, candidates[label], labels[0], candidates[labels[0]], base))
    return out


def _difference(label: str, rows: list[dict], ref_label: str, ref_rows: list[dict], base: dict[tuple, dict]) -> dict:
    """Score of ``label`` minus score of ``ref_label`` on the episodes both share with the
    baseline, with a bootstrap error that resamples those episodes jointly (within each bin), so
    that what the scenes do to both candidates alike cancels."""
    mine = {episode_key(r): r for r in rows}
    theirs = {episode_key(r): r for r in ref_rows}
    shared = defaultdict(list)  # size bin -> [(mine, theirs, baseline)]
    for key, row in mine.items():
        if key in theirs and key in base:
            shared[str(row["size_bin"])].append((row, theirs[key], base[key]))
    if not shared:
        return {"candidate": label, "reference": ref_label, "episodes": 0, "delta": None, "delta_se": None}
    steps = [np.array([[float(r["steps"]) for r in triple] for triple in shared[b]]) for b in sorted(shared)]
    delta = float(np.mean([s[:, 0].mean() / s[:, 2].mean() - s[:, 1].mean() / s[:, 2].mean() for s in steps]))
    samples = np.mean([(m[:, 0] - m[:, 1]) / m[:, 2] for m in _resampled_means(steps)], axis=0)
    return {"candidate": label, "reference": ref_label, "episodes": int(sum(len(s) for s in steps)),
            "delta": delta, "delta_se": float(samples.std(ddof=1))}


def _compare_one(label: str, rows: list[dict], base: dict[tuple, dict]) -> dict:
    pairs = defaultdict(list)  # size bin -> [(candidate row, baseline row)]
    unpaired = 0
    for row in rows:
        other = base.get(episode_key(row))
        if other is None:
            unpaired += 1
        else:
            pairs[str(row["size_bin"])].append((row, other))
    bins = sorted(pairs, key=bin_sort_key)
    by_bin = []
    for b in bins:
        cand = [p[0] for p in pairs[b]]
        ref = [p[1] for p in pairs[b]]
        steps, ref_steps = _mean(cand, "steps"), _mean(ref, "steps")
        by_bin.append({
            "size_bin": b,
            "episodes": len(cand),
            "steps": steps,
            "baseline_steps": ref_steps,
            "ratio": steps / ref_steps,
            "coverage_pct": 100.0 * _mean(cand, "coverage"),
            "coverage_gap_pt": 100.0 * (_mean(cand, "coverage") - _mean(ref, "coverage")),
            "tail": _tail(cand),
            "baseline_tail": _tail(ref),
            "complete": sum(r["done_reason"] == "complete" for r in cand),
            "baseline_complete": sum(r["done_reason"] == "complete" for r in ref),
            **_stall_fields(cand, ref),
        })
    score = float(np.mean([r["ratio"] for r in by_bin])) if by_bin else None
    every = [p for b in bins for p in pairs[b]]
    overall = None
    if every:
        cand, ref = [p[0] for p in every], [p[1] for p in every]
        overall = {
            "episodes": len(cand), "steps": _mean(cand, "steps"), "baseline_steps": _mean(ref, "steps"),
            "ratio": _mean(cand, "steps") / _mean(ref, "steps"), "coverage_pct": 100.0 * _mean(cand, "coverage"),
            "coverage_gap_pt": 100.0 * (_mean(cand, "coverage") - _mean(ref, "coverage")),
            "complete": sum(r["done_reason"] == "complete" for r in cand),
            "baseline_complete": sum(r["done_reason"] == "complete" for r in ref),
            **_stall_fields(cand, ref),
        }
    return {
        "candidate": label,
        "paired": sum(r["episodes"] for r in by_bin),
        "unpaired": unpaired,
        "score": score,
        "score_se": bootstrap_se([pairs[b] for b in bins]) if by_bin else None,
        "bins": by_bin,
        "all": overall,
    }


def _mean(rows: list[dict], column: str) -> float:
    return float(np.mean([float(r[column]) for r in rows]))


def _stall_fields(cand: list[dict], ref: list[dict]) -> dict:
    return {"stall_max": stall_max(cand), "baseline_stall_max": stall_max(ref),
            "goal_switches": mean_goal_switches(cand), "baseline_goal_switches": mean_goal_switches(ref)}


def _pair_text(mine, theirs, fmt: str) -> str:
    """``mine / theirs``, a blank for a figure the run does not have."""
    return " / ".join("" if v is None else format(v, fmt) for v in (mine, theirs))


def _tail(rows: list[dict]) -> float | None:
    """Mean steps after 95 % coverage over the episodes that reached it (None if none did)."""
    tails = [int(r["steps"]) - int(r["steps_to_95"]) for r in rows if int(r.get("steps_to_95", -1) or -1) >= 0]
    return float(np.mean(tails)) if tails else None


def _pair_steps(bins: list[list[tuple[dict, dict]]]) -> list[np.ndarray]:
    """Per non-empty bin, its pairs' steps as an (episodes, 2) array."""
    return [np.array([[float(a["steps"]), float(b["steps"])] for a, b in p]) for p in bins if p]


def bootstrap_se(bins: list[list[tuple[dict, dict]]]) -> float:
    steps = _pair_steps(bins)
    return float(np.mean([m[:, 0] / m[:, 1] for m in _resampled_means(steps)], axis=0).std(ddof=1))


def pooled_ratio_se(bins: list[list[tuple[dict, dict]]]) -> float:
    """Bootstrap standard error of (mean steps of the first run of each pair) / (mean steps of the
    second) over all the pairs pooled, each bin's episodes resampled within the bin: a sweep
    fixes how many episodes each bin has, so a resample that moved episodes between bins would
    add the spread between bins to the error."""
    steps = _pair_steps(bins)
    if not steps:
        raise ValueError("pooled_ratio_se needs at least one pair")
    counts = np.array([len(s) for s in steps], dtype=float)
    totals = sum(n * m for n, m in zip(counts, _resampled_means(steps)))  # (samples, 2): pooled sums
    return float((totals[:, 0] / totals[:, 1]).std(ddof=1))


def _resampled_means(bins: list[np.ndarray]) -> list[np.ndarray]:
    """Per bin (an episodes x runs array of steps), the runs' mean steps over each of
    ``BOOTSTRAP_SAMPLES`` resamples of the bin's episodes: (samples, runs). An episode is drawn
    with all its runs at once, so what a scene does to all of them alike stays paired."""
    rng = np.random.default_rng(_BOOTSTRAP_SEED)
    return [s[rng.integers(0, len(s), size=(BOOTSTRAP_SAMPLES, len(s)))].mean(axis=1) for s in bins]


def compare_markdown(result: dict) -> str:
    """One table per candidate, the layout of the model card's selection tables."""
    lines = []
    for c in result["candidates"]:
        se = f" ± {c['score_se']:.3f}" if c["score_se"] is not None else ""
        score = f"{c['score']:.3f}{se}" if c["score"] is not None else "n/a"
        lines += [f"**{c['candidate']}** vs {result['baseline']}: score {score} "
                  f"({c['paired']} paired episodes, {c['unpaired']} without a baseline episode)", ""]
        lines += ["| size bin | episodes | steps | baseline steps | ratio | coverage % | gap pt | tail after 95 % | baseline tail "
                  "| complete | longest stall / baseline's | goal switches per plan / baseline's |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in c["bins"]:
            tail = "" if r["tail"] is None else f"{r['tail']:.0f}"
            btail = "" if r["baseline_tail"] is None else f"{r['baseline_tail']:.0f}"
            lines.append(
                f"| {r['size_bin']} | {r['episodes']} | {r['steps']:.1f} | {r['baseline_steps']:.1f} | {r['ratio']:.3f} "
                f"| {r['coverage_pct']:.2f} | {r['coverage_gap_pt']:+.2f} | {tail} | {btail} "
                f"| {r['complete']}/{r['episodes']} | {_pair_text(r['stall_max'], r['baseline_stall_max'], 'd')} "
                f"| {_pair_text(r['goal_switches'], r['baseline_goal_switches'], '.2f')} |"
            )
        a = c["all"]
        if a is not None:
            lines.append(
                f"| **all** | {a['episodes']} | {a['steps']:.1f} | {a['baseline_steps']:.1f} | {a['ratio']:.3f} "
                f"| {a['coverage_pct']:.2f} | {a['coverage_gap_pt']:+.2f} | | | {a['complete']}/{a['episodes']} "
                f"| {_pair_text(a['stall_max'], a['baseline_stall_max'], 'd')} "
                f"| {_pair_text(a['goal_switches'], a['baseline_goal_switches'], '.2f')} |"
            )
        lines.append("")
    if result.get("differences"):
        lines += ["Score differences on the episodes both candidates share, resampled jointly:", "",
                  "| candidate | minus | episodes | score difference |", "|---|---|---:|---:|"]
        for d in result["differences"]:
            diff = "n/a" if d["delta"] is None else f"{d['delta']:+.3f} ± {d['delta_se']:.3f}"
            lines.append(f"| {d['candidate']} | {d['reference']} | {d['episodes']} | {diff} |")
        lines.append("")
    return "\n".join(lines)
