"""Figures: the plot functions on tiny synthetic data, and one short real `ncm eval` whose figures
are embedded in summary.md and whose coverage curves survive a resume."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from ncm_cli.config import compose
from ncm_cli.experiments import plots
from ncm_cli.experiments.evaluate import EPISODE_COLUMNS, curve_path, job_key, run_eval, save_curve

FAST = ["sim=grid", "log.mcap=false", "episode.max_steps_base=60", "episode.max_steps_per_m2=0"]


def ncm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ncm_cli.cli", *args], capture_output=True, text=True, timeout=300)


def rows_of(run_dir: Path) -> list[dict]:
    with open(run_dir / "episodes.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def assert_png(path: Path) -> None:
    with Image.open(path) as image:
        assert image.format == "PNG"
        image.verify()
    with Image.open(path) as image:
        width, height = image.size
        assert width > 300 and height > 200


@pytest.fixture(scope="module")
def settings():
    return plots.PlotSettings.from_cfg(compose([]))


def synthetic_eval() -> tuple[list[dict], dict]:
    rows, curves = [], {}
    for size_bin, area, cap in (("small", 25.0, 50), ("large", 90.0, 120)):
        for planner, speed in (("greedy", 0.02), ("coscan", 0.03)):
            for seed in range(3):
                steps = int(min(cap, 1.0 / speed + 5 * seed))
                curve = np.minimum(1.0, 0.2 + speed * np.arange(1, steps + 1)).astype(np.float32)
                row = {"scene": f"procedural-{size_bin}-0", "scene_spec": f"procedural:{size_bin}:0", "area_m2": area,
                       "size_bin": size_bin, "planner": planner, "robots": 3, "seed": seed, "steps": steps,
                       "coverage": float(curve[-1]), "done_reason": "complete" if curve[-1] >= 1.0 else "max_steps"}
                rows.append(row)
                curves[job_key(row)] = curve
    return rows, curves


def test_padding_keeps_an_ended_episode_at_its_final_coverage():
    stack = plots.padded([np.array([0.1, 0.5]), np.array([0.2, 0.3, 0.4, 0.9])])
    assert stack.tolist() == [[0.1, 0.5, 0.5, 0.5], [0.2, 0.3, 0.4, 0.9]]


def test_plot_functions_write_the_same_valid_pngs_twice(tmp_path, settings):
    rows, curves = synthetic_eval()
    del curves[job_key(rows[0])]  # an episode from before curves were stored
    metrics = [{"update": str(u), "env_steps": str(400 * u), "episode_steps_mean": str(400 - u), "coverage_mean": "0.9",
                "pg_loss": str(0.1 / u), "v_loss": "", "entropy": "nan"} for u in range(1, 15)]
    ablation = [{"variant": "full", "planner": "ncm", "steps": 40.0, "steps_change_pct_vs_full": 0.0,
                 "paper_steps_change_pct_vs_full": None},
                {"variant": "geodesic", "planner": "ncm-geodesic", "steps": 50.0, "steps_change_pct_vs_full": 25.0,
                 "paper_steps_change_pct_vs_full": 18.7}]
    ablation_rows = [{"planner": "ncm", "steps": s} for s in (38, 42)] + [{"planner": "ncm-geodesic", "steps": 50}]
    generalize_rows = [{**r, "robots": 2 + r["seed"]} for r in rows]

    def draw(folder: Path) -> list[Path]:
        return [
            *(path for _, path in plots.eval_figures(rows, curves, folder, settings)),
            plots.generalize_figure(generalize_rows, folder / plots.GENERALIZE_FIGURE, settings),
            plots.ablation_figure(ablation, ablation_rows, ["no-history: no model"], folder / plots.ABLATION_FIGURE,
                                  settings),
            plots.training_figure(metrics, folder / plots.TRAINING_FIGURE, settings),
        ]

    first, second = draw(tmp_path / "a"), draw(tmp_path / "b")
    for a, b in zip(first, second):
        assert_png(a)
        assert a.read_bytes() == b.read_bytes(), a.name
    assert not list((tmp_path / "a").glob(".*.tmp"))  # written atomically: no temporary left


def test_a_planner_keeps_its_colour_in_every_figure(settings):
    assert settings.colour("coscan") == compose([]).plots.colors.coscan
    assert settings.colour("ncm-geodesic") == settings.colour("ncm-geodesic") != settings.colour("ncm")
    assert settings.spread_words() == "min-max over episodes"


def test_a_failing_figure_warns_and_keeps_the_results(tmp_path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("no ink")

    with pytest.raises(RuntimeError):  # under pytest a broken figure fails loudly
        plots.draw_safely("figure", broken)
    monkeypatch.delenv("PYTEST_CURRENT_TEST")
    monkeypatch.setattr(plots, "eval_figures", broken)
    out = tmp_path / "run"
    run_eval([compose([*FAST, "planner=greedy", "scenes=procedural:small:0", f"out={out}"])], overrides=[],
             run_dir=out, resuming=False)
    assert "could not draw the eval figures (RuntimeError: no ink)" in capsys.readouterr().err
    summary = (out / "summary.md").read_text()
    assert "| small | greedy | 1 |" in summary and "![" not in summary
    assert len(rows_of(out)) == 1


def test_eval_embeds_its_figures_and_resume_keeps_the_curves(tmp_path):
    out = tmp_path / "run"
    proc = ncm("eval", *FAST, "planner=greedy,coscan", "scenes=procedural:small:0,1", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = rows_of(out)
    summary = (out / "summary.md").read_text()
    for name in (plots.COVERAGE_FIGURE, plots.STEPS_FIGURE):
        assert_png(out / name)
        assert f"]({name})" in summary
    curves = {job_key(r): np.load(curve_path(out, *job_key(r))) for r in rows}
    for row in rows:
        curve = curves[job_key(row)]
        assert len(curve) == int(row["steps"]) and curve[-1] == pytest.approx(float(row["coverage"]), abs=1e-4)

    # An interruption lost the last episode, and the first was run before curves were stored.
    with open(out / "episodes.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=EPISODE_COLUMNS)
        writer.writeheader()
        writer.writerows(rows[:-1])
    curve_path(out, *job_key(rows[0])).unlink()
    kept = curve_path(out, *job_key(rows[1])).read_bytes()
    proc = ncm("eval", f"resume={out}")
    assert proc.returncode == 0, proc.stderr
    assert len(rows_of(out)) == 4
    assert curve_path(out, *job_key(rows[1])).read_bytes() == kept
    assert np.array_equal(np.load(curve_path(out, *job_key(rows[-1]))), curves[job_key(rows[-1])])
    assert not curve_path(out, *job_key(rows[0])).exists()
    assert "leaves out 1 episode(s)" in (out / "summary.md").read_text()
    assert_png(out / plots.COVERAGE_FIGURE)


def test_training_draws_its_curve_at_each_checkpoint(tmp_path):
    from ncm_cli.train.trainer import train_cli, train_overrides

    run = tmp_path / "train"
    tiny = ["scene=procedural:small:0", "train.scenes=procedural:small:0-2", "train.episodes_per_update=1",
            "train.workers=1", "train.save_every=1", "train.minibatches=2", "train.epochs=1",
            "episode.max_steps_base=30", "episode.max_steps_per_m2=0"]
    train_cli(compose(train_overrides([*tiny, "train.updates=1", f"out={run}"])))
    assert_png(run / plots.TRAINING_FIGURE)
    first = (run / plots.TRAINING_FIGURE).read_bytes()
    train_cli(None, resume_dir=run, overrides=["train.updates=2"])
    assert (run / plots.TRAINING_FIGURE).read_bytes() != first  # redrawn with update 2


def test_plot_redraws_a_training_run_and_an_eval_run_from_their_files(tmp_path):
    from ncm_cli.experiments import runio
    from tests.test_cli import assert_one_line_error

    repo = Path(__file__).resolve().parents[1]
    metrics = runio.read_csv(repo / "runs" / "train" / "ncm-default" / "metrics.csv")[:12]
    train = tmp_path / "train"
    train.mkdir()
    runio.write_csv(train / "metrics.csv", metrics, list(metrics[0]))
    proc = ncm("plot", str(train))
    assert proc.returncode == 0, proc.stderr
    assert_png(train / plots.TRAINING_FIGURE)

    rows, curves = synthetic_eval()
    run = tmp_path / "eval"
    run.mkdir()
    runio.write_csv(run / "episodes.csv", rows, list(rows[0]))
    for row in rows:
        save_curve(run, row, curves[job_key(row)])
    proc = ncm("plot", str(run))
    assert proc.returncode == 0, proc.stderr
    for name in (plots.COVERAGE_FIGURE, plots.STEPS_FIGURE):
        assert_png(run / name)
    assert_one_line_error(ncm("plot", str(tmp_path)), "holds no metrics.csv or warmstart.csv")
