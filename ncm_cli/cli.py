"""The ``ncm`` command line.

Every command composes its configuration from ``conf/`` with Hydra: the Typer options are
shorthands for overrides (``--robots 9`` is ``robots=9``), and any trailing ``key=value`` or
``group=choice`` argument is passed to Hydra as it is.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import List, Optional

import typer
from omegaconf import DictConfig, OmegaConf

from ncm_cli.errors import EXIT_BAD_INPUT, NcmError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Multi-robot active mapping: simulate, evaluate and train exploration planners.",
)
scenes_app = typer.Typer(no_args_is_help=True, help="Inspect scenes: previews and statistics.")
bench_app = typer.Typer(no_args_is_help=True, help="Speed benchmarks (robot-steps/s, planning ms).")
app.add_typer(scenes_app, name="scenes")
app.add_typer(bench_app, name="bench")

OVERRIDES = typer.Argument(None, help="Hydra overrides, e.g. sim=grid planner=coscan seed=3", show_default=False)


def _option_overrides(**options) -> list[str]:
    return [f"{key}={value}" for key, value in options.items() if value is not None]


def _compose(
    overrides: Optional[List[str]],
    *,
    show_cfg: bool = False,
    **options,
) -> DictConfig:
    from ncm_cli.config import compose, to_yaml

    cfg = compose(_option_overrides(**options) + list(overrides or []))
    _validate(cfg)
    if show_cfg:
        typer.echo(to_yaml(cfg), nl=False)
        raise typer.Exit(0)
    return cfg


def _validate(cfg: DictConfig) -> None:
    for key in ("robots", "episodes", "jobs"):
        value = cfg.get(key)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise NcmError(f"{key} must be an integer >= 1, got {value!r}")
    if not isinstance(cfg.seed, int) or isinstance(cfg.seed, bool):
        raise NcmError(f"seed must be an integer, got {cfg.seed!r}")


def _sweep_configs(planners: list[str], overrides: list[str]) -> list[DictConfig]:
    """One config per planner. In a sweep, a `planner.KEY=...` override goes to the planners
    that have KEY (`planner=ncm,coscan planner.checkpoint=m.pt`); a key none of them has is an error."""
    from ncm_cli.config import compose

    if len(planners) <= 1:
        cfg = compose(overrides + [f"planner={p}" for p in planners])
        _validate(cfg)
        return [cfg]
    absent = object()

    def has(base: DictConfig, item: str) -> bool:
        key = item.lstrip("+~").split("=", 1)[0].split(".", 1)[1]
        return OmegaConf.select(base.planner, key, default=absent) is not absent

    shared = [o for o in overrides if not o.lstrip("+~").startswith("planner.")]
    specific = [o for o in overrides if o.lstrip("+~").startswith("planner.")]
    bases = {p: compose(shared + [f"planner={p}"]) for p in planners}
    for item in specific:
        if not any(has(b, item) for b in bases.values()):
            raise NcmError(f"unknown config key '{item.split('=', 1)[0]}' for planners {', '.join(planners)}")
    configs = []
    for p, base in bases.items():
        cfg = compose(shared + [f"planner={p}"] + [o for o in specific if has(base, o)])
        _validate(cfg)
        configs.append(cfg)
    return configs


def _not_yet(command: str, issue: str) -> None:
    raise NcmError(f"`ncm {command}` is not yet available: {issue}")


CFG_OPT = typer.Option(False, "--cfg", help="Print the composed config and exit.")


@app.command("eval")
def eval_command(
    overrides: Optional[List[str]] = OVERRIDES,
    robots: Optional[int] = typer.Option(None, "--robots", "-n", help="Robots per episode."),
    seed: Optional[int] = typer.Option(None, "--seed", help="First seed."),
    episodes: Optional[int] = typer.Option(None, "--episodes", "-e", help="Seeds per scene."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Run directory (default runs/eval/<time>)."),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", help="Parallel worker processes."),
    cfg_only: bool = CFG_OPT,
) -> None:
    """Run planners over a scene set and write episodes.csv + summary tables.

    `planner=greedy,coscan` runs several planners in one sweep; `resume=<run dir>` continues an
    interrupted run (finished episodes are kept).
    """
    from ncm_cli.config import to_yaml
    from ncm_cli.experiments import runio
    from ncm_cli.experiments.evaluate import run_eval, split_sweep

    given = _option_overrides(robots=robots, seed=seed, episodes=episodes, out=out) + list(overrides or [])
    resume, given = split_sweep(given, "resume")
    run_dir = None
    if resume:
        run_dir = Path(resume[0])
        spec = runio.load_run_spec(run_dir, "eval")
        given = [o for o in spec["overrides"] if not o.startswith("out=")] + [f"out={run_dir}"]
    if any(o.startswith("scene=") for o in given) and not any(o.startswith("scenes=") for o in given):
        given.append("scenes=null")  # `scene=X` means just that scene, not the default set
    planners, rest = split_sweep(given, "planner")
    if jobs is not None:
        rest.append(f"jobs={jobs}")
    configs = _sweep_configs(planners, rest)
    if cfg_only:
        typer.echo("\n---\n".join(to_yaml(c) for c in configs), nl=False)
        raise typer.Exit(0)
    run_eval(configs, overrides=given, run_dir=run_dir, resuming=bool(resume))


@app.command("train")
def train_command(
    overrides: Optional[List[str]] = OVERRIDES,
    robots: Optional[int] = typer.Option(None, "--robots", "-n"),
    seed: Optional[int] = typer.Option(None, "--seed"),
    out: Optional[Path] = typer.Option(None, "--out", "-o"),
    cfg_only: bool = CFG_OPT,
) -> None:
    """Train the NeuralCoMapping planner with PPO (`resume=<run dir>` continues a run)."""
    from ncm_cli.config import compose, to_yaml
    from ncm_cli.experiments.evaluate import split_sweep
    from ncm_cli.train import train_cli
    from ncm_cli.train.trainer import train_overrides

    given = _option_overrides(robots=robots, seed=seed, out=out) + list(overrides or [])
    resume, given = split_sweep(given, "resume")
    if resume:
        train_cli(None, resume_dir=Path(resume[0]), overrides=given)
        return
    cfg = compose(train_overrides(given))  # planner=ncm sim=grid unless given
    _validate(cfg)
    if cfg_only:
        typer.echo(to_yaml(cfg), nl=False)
        raise typer.Exit(0)
    train_cli(cfg)


@app.command("ablate")
def ablate_command(
    overrides: Optional[List[str]] = OVERRIDES,
    robots: Optional[int] = typer.Option(None, "--robots", "-n"),
    seed: Optional[int] = typer.Option(None, "--seed"),
    episodes: Optional[int] = typer.Option(None, "--episodes", "-e"),
    out: Optional[Path] = typer.Option(None, "--out", "-o"),
    cfg_only: bool = CFG_OPT,
) -> None:
    """Evaluate the paper's ablations of the learned planner."""
    _compose(overrides, robots=robots, seed=seed, episodes=episodes, out=out, show_cfg=cfg_only)
    _not_yet("ablate", "the ablations need the learned planner (NeuralCoMapping issue)")


@app.command("generalize")
def generalize_command(
    overrides: Optional[List[str]] = OVERRIDES,
    seed: Optional[int] = typer.Option(None, "--seed"),
    episodes: Optional[int] = typer.Option(None, "--episodes", "-e"),
    out: Optional[Path] = typer.Option(None, "--out", "-o"),
    cfg_only: bool = CFG_OPT,
) -> None:
    """Evaluate a model trained with one robot count on other robot counts."""
    _compose(overrides, seed=seed, episodes=episodes, out=out, show_cfg=cfg_only)
    _not_yet("generalize", "generalisation runs need the learned planner (NeuralCoMapping issue)")


@app.command("replay")
def replay_command(
    log: Path = typer.Argument(..., help="An episode log (.mcap) written by ncm eval."),
    video: Optional[Path] = typer.Option(None, "--video", help="Render the exploration to .mp4 or .gif."),
    png: Optional[Path] = typer.Option(None, "--png", help="Render one frame (the final one by default)."),
    step: Optional[int] = typer.Option(None, "--step", help="The step --png renders."),
    overrides: Optional[List[str]] = OVERRIDES,
) -> None:
    """Summarise an episode log; render it as a video or a frame."""
    from rich.console import Console

    from ncm_cli.logs import replay_cli

    replay_cli(log, video, png, step, Console(), cfg=_compose(overrides))


@scenes_app.command("show")
def scenes_show(
    scene: str = typer.Argument(..., help="procedural:<bin>:<seed>, a map YAML or a mesh."),
    out: Path = typer.Option(Path("scene.png"), "--out", "-o", help="PNG to write."),
    robots: Optional[int] = typer.Option(None, "--robots", "-n"),
    seed: Optional[int] = typer.Option(None, "--seed"),
    overrides: Optional[List[str]] = OVERRIDES,
) -> None:
    """Render a scene preview with its start poses."""
    import numpy as np

    from ncm_cli.scene import load_scene, render_preview, sample_start_poses

    cfg = _compose(overrides, robots=robots, seed=seed)
    loaded = load_scene(scene, cfg)
    starts = sample_start_poses(loaded, cfg.robots, np.random.default_rng(cfg.seed), cfg)
    render_preview(loaded, starts, out)
    typer.echo(f"wrote {out}")


@scenes_app.command("stats")
def scenes_stats(
    scenes: str = typer.Argument(..., help="A scene, a directory, a glob or procedural:<bins>:<seeds>."),
    overrides: Optional[List[str]] = OVERRIDES,
) -> None:
    """Print area, size bin and dimensions of each scene as a table."""
    from rich.console import Console
    from rich.table import Table

    from ncm_cli.scene import load_scene, resolve_scene_set, scene_stats

    cfg = _compose(overrides)
    table = Table(title="scenes")
    columns = ["name", "free m2", "bin", "size m", "grid", "res m"]
    for column in columns:
        table.add_column(column, justify="left" if column == "name" else "right", no_wrap=True)
    for spec in resolve_scene_set(scenes):
        s = scene_stats(load_scene(spec, cfg))
        table.add_row(
            s["name"],
            f"{s['free_area_m2']:.1f}",
            s["size_bin"],
            f"{s['width_m']:.1f} x {s['height_m']:.1f}",
            f"{s['grid_shape'][1]} x {s['grid_shape'][0]}",
            f"{s['resolution']:.3f}",
        )
    Console(width=max(Console().width, 100)).print(table)


BENCH_JSON = typer.Option(False, "--json", help="One JSON object on stdout instead of a table.")


@bench_app.command("sim")
def bench_sim_command(
    overrides: Optional[List[str]] = OVERRIDES,
    steps: Optional[int] = typer.Option(None, "--steps", help="Steps per scene and backend."),
    as_json: bool = BENCH_JSON,
) -> None:
    """Simulator robot-steps per second (3 robots, depth included) for both backends."""
    from ncm_cli.experiments.bench import bench_sim_cli

    cfg = _compose(overrides)
    bench_sim_cli(cfg, steps=steps, as_json=as_json)


@bench_app.command("episode")
def bench_episode_command(
    overrides: Optional[List[str]] = OVERRIDES,
    steps: Optional[int] = typer.Option(None, "--steps", help="Steps per episode run."),
    as_json: bool = BENCH_JSON,
) -> None:
    """End-to-end robot-steps per second and global planning ms per planner."""
    from ncm_cli.experiments.bench import bench_episode_cli

    cfg = _compose(overrides)
    bench_episode_cli(cfg, steps=steps, as_json=as_json)


@bench_app.command("plan")
def bench_plan_command(
    overrides: Optional[List[str]] = OVERRIDES,
    as_json: bool = BENCH_JSON,
) -> None:
    """Global planning ms of NeuralCoMapping (network alone and with FMM fields) and CoScan."""
    from ncm_cli.ncm.bench import bench_plan_cli

    cfg = _compose(["planner=ncm"] + list(overrides or []))
    bench_plan_cli(cfg, as_json)


def main(argv: Optional[List[str]] = None) -> None:
    """Entry point: bad input -> one line on stderr and exit 2, never a traceback."""
    try:
        result = app(args=argv, standalone_mode=False)
    except NcmError as exc:
        typer.echo(f"ncm: error: {exc}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.TyperException as exc:  # usage errors: unknown option, missing argument, ...
        if "NoArgsIsHelp" in type(exc).__name__:
            typer.echo(exc.format_message())
            sys.exit(0)
        typer.echo(f"ncm: error: {exc.format_message()}", err=True)
        sys.exit(EXIT_BAD_INPUT if exc.exit_code in (0, 1, 2) else exc.exit_code)
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("ncm: interrupted", err=True)
        sys.exit(130)
    sys.exit(result if isinstance(result, int) else 0)


if __name__ == "__main__":
    main()
