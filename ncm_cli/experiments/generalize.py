"""``ncm generalize``: planners (by default the learned one, trained with 3 robots, and CoScan)
with other team sizes, the paper's Table 5.

One ``ncm eval`` sweep per robot count (``generalize.robots``) under ``<run dir>/robots-<n>/``,
each a complete eval run of its own; then ``generalize.md`` / ``generalize.json`` in the run dir:
per robot count and planner the mean steps and coverage, and the change in steps against the
best other planner at that count.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from ncm_cli.experiments import plots, runio
from ncm_cli.experiments.evaluate import check_sweep, compare_within, group_means, run_eval


def subrun_dir(run_dir: Path, robots: int) -> Path:
    return Path(run_dir) / f"robots-{robots}"


def generalize_table(rows: list[dict]) -> list[dict]:
    return compare_within(group_means(rows, lambda r: (int(r["robots"]), str(r["planner"]))), "robots")


def generalize_markdown(table: list[dict]) -> str:
    lines = [
        "| robots | planner | episodes | complete | coverage % | steps | change vs best other |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    for r in table:
        change = "" if r["steps_change_pct_vs_best_other"] is None else f"{r['steps_change_pct_vs_best_other']:+.1f}%"
        lines.append(
            f"| {r['robots']} | {r['planner']} | {r['episodes']} | {r['complete']} | {r['coverage_pct']:.1f} "
            f"| {r['steps']:.1f} | {change} |"
        )
    return "\n".join(lines) + "\n"


def run_generalize(configs_by_robots: dict[int, list[DictConfig]], overrides: list[str], run_dir: Path,
                   resuming: bool) -> Path:
    """``configs_by_robots``: robot count -> one config per planner (composed with ``robots=n``)."""
    from rich.console import Console

    run_dir = Path(run_dir)
    for configs in configs_by_robots.values():  # every count fails fast, before anything is written
        check_sweep(configs)
    if not resuming:
        runio.save_run_spec(run_dir, "generalize", overrides, {"robots": sorted(configs_by_robots)})
    rows: list[dict] = []
    for robots, configs in sorted(configs_by_robots.items()):
        sub = subrun_dir(run_dir, robots)
        run_eval(configs, overrides=[*overrides, f"robots={robots}", f"out={sub}"], run_dir=sub,
                 resuming=resuming and (sub / runio.RUN_FILE).is_file(),
                 resume_hint=f"ncm generalize resume={run_dir}")
        rows += runio.read_csv(sub / "episodes.csv")
    table = generalize_table(rows)
    runio.write_json(run_dir / "generalize.json", {"rows": table})
    text = generalize_markdown(table)
    runio.atomic_write_text(run_dir / "generalize.md", text)
    console = Console(stderr=True)
    cfg = next(iter(configs_by_robots.values()))[0]
    figures = plots.draw_safely("generalize figure", lambda: [plots.generalize_figure(
        rows, run_dir / plots.GENERALIZE_FIGURE, plots.PlotSettings.from_cfg(cfg))], console)
    if figures:
        images = plots.markdown_images(run_dir, [("mean steps against team size per planner", figures[0])])
        runio.atomic_write_text(run_dir / "generalize.md", images + "\n" + text)
    Console().print(_rich_table(table))
    console.print(f"wrote {run_dir / 'generalize.md'}, {run_dir / 'generalize.json'}" + "".join(f", {p}" for p in figures))
    return run_dir


def _rich_table(table: list[dict]):
    from rich.table import Table

    out = Table(title="ncm generalize: mean over episodes")
    for column in ("robots", "planner", "episodes", "complete", "coverage %", "steps", "vs best other"):
        out.add_column(column, justify="left" if column == "planner" else "right")
    for r in table:
        change = r["steps_change_pct_vs_best_other"]
        out.add_row(str(r["robots"]), r["planner"], str(r["episodes"]), str(r["complete"]), f"{r['coverage_pct']:.1f}",
                    f"{r['steps']:.1f}", "" if change is None else f"{change:+.1f}%")
    return out
