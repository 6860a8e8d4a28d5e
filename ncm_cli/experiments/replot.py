"""``ncm plot``: a run's figures drawn again from its files, whichever command wrote them. It
stands above plots.py, which draws them, and evaluate.py, which reads an eval run's files."""

from __future__ import annotations

from pathlib import Path

from ncm_cli.errors import NcmError
from ncm_cli.experiments import runio
from ncm_cli.experiments.evaluate import write_figures
from ncm_cli.experiments.plots import training_curve, warmstart_curve


def replot(run_dir: Path, cfg=None, console=None) -> list[Path]:
    """Draw a run's figures again from its files: ``metrics.csv`` (a training run) gives
    ``training_curve.png``, ``warmstart.csv`` (its warm start) ``warmstart_curve.png``,
    ``episodes.csv`` (an eval run) the coverage and per-bin figures. For runs from before a
    figure existed, or after changing ``plots.*`` settings."""
    run_dir = Path(run_dir)
    sources = {"metrics.csv": "updates", "warmstart.csv": "warm-start iteration", "episodes.csv": "episodes"}
    present = {name: runio.read_csv(run_dir / name) for name in sources if (run_dir / name).is_file()}
    if not present:
        raise NcmError(f"{run_dir} holds no metrics.csv or warmstart.csv (ncm train) and no episodes.csv (ncm eval)")
    if not any(present.values()):  # a run stopped before its first row: say which file is empty
        name = next(iter(present))
        raise NcmError(f"{run_dir / name} holds no {sources[name]} yet: nothing to draw")
    drawn: list[Path] = []
    if present.get("metrics.csv"):
        drawn += training_curve(run_dir, present["metrics.csv"], cfg, console)
    if present.get("warmstart.csv"):
        drawn += warmstart_curve(run_dir, present["warmstart.csv"], cfg, console)
    if present.get("episodes.csv"):
        drawn += [path for _, path in write_figures(run_dir, present["episodes.csv"], cfg, console)]
    return drawn
