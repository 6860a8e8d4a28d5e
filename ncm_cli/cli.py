"""The ``ncm`` command line.

Every command composes its configuration from ``conf/`` with Hydra: the Typer options are
shorthands for overrides (``--robots 9`` is ``robots=9``), and any trailing ``key=value`` or
``group=choice`` argument is passed to Hydra as it is.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import List, Optional

import typer
from omegaconf import DictConfig, OmegaConf

from ncm_cli import stop
from ncm_cli.errors import EXIT_BAD_INPUT, EXIT_RUN_ABORTED, NcmError, RunAborted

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
    that have KEY (`planner=ncm,coscan planner.checkpoint=m.pt`); a key none of them has is an error.
    `+planner.KEY=...` goes to the planners that lack KEY and take keys of their own (planner=custom)."""
    from ncm_cli.config import compose
    from ncm_cli.config_schema import takes_own_keys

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

    def applies(p: str, item: str) -> bool:
        # `+planner.KEY=v` adds a key (a custom planner's own setting) to the planners that lack it.
        if item.startswith("+") and not item.startswith("++"):
            return not has(bases[p], item) and takes_own_keys("planner", p)
        return has(bases[p], item)

    for item in specific:
        if not any(applies(p, item) for p in bases):
            raise NcmError(f"unknown config key '{item.split('=', 1)[0]}' for planners {', '.join(planners)}")
    configs = []
    for p, base in bases.items():
        cfg = compose(shared + [f"planner={p}"] + [o for o in specific if applies(p, o)])
        _validate(cfg)
        configs.append(cfg)
    return configs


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
    from ncm_cli.experiments.evaluate import run_eval, split_sweep

    given = _option_overrides(robots=robots, seed=seed, episodes=episodes, out=out) + list(overrides or [])
    run_dir, given = _resume_overrides(given, "eval")
    given = _default_scenes(given, None)
    if not any(o.startswith("planner=") for o in given):
        # Recorded in run.yaml like a given override, so that a resume runs the same planners.
        given = given + [f"planner={','.join(_eval_planners(given))}"]
    planners, rest = split_sweep(given, "planner")
    if jobs is not None:
        rest.append(f"jobs={jobs}")
    configs = _sweep_configs(planners, rest)
    if cfg_only:
        typer.echo("\n---\n".join(to_yaml(c) for c in configs), nl=False)
        raise typer.Exit(0)
    run_eval(configs, overrides=given, run_dir=run_dir, resuming=run_dir is not None)


@app.command("train")
def train_command(
    overrides: Optional[List[str]] = OVERRIDES,
    robots: Optional[int] = typer.Option(None, "--robots", "-n"),
    seed: Optional[int] = typer.Option(None, "--seed"),
    out: Optional[Path] = typer.Option(None, "--out", "-o"),
    cfg_only: bool = CFG_OPT,
) -> None:
    """Train a learned planner with PPO: planner=ncm (the default), ans_cen or ans_decen.

    `train.warmstart=coscan` imitates a teacher planner first (ncm only); `resume=<run dir>`
    continues a run."""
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


@app.command("average")
def average_command(
    models: List[Path] = typer.Argument(..., help="Model files or training checkpoints of one architecture, fine-tuned from one parent."),
    out: Path = typer.Option(..., "--out", "-o", help="The averaged model file to write."),
    parent: Optional[Path] = typer.Option(None, "--parent", help="The model they were fine-tuned from: also print each one's step from it and the cosines between the steps."),
) -> None:
    """Average NeuralCoMapping actors weight by weight (a uniform model soup of PPO fine-tunes that
    share a parent); the file runs as planner.checkpoint=<out> and records its sources."""
    from ncm_cli.ncm.average import average_models, steps_from_parent

    models = list(models)
    spread = steps_from_parent(models, parent) if parent is not None else None
    payload = average_models(models, out, parent)
    if spread is not None:
        typer.echo(f"weight norm of the parent {parent}: {spread['parent_norm']:.3f}")
        for i, (path, norm) in enumerate(zip(models, spread["step_norm"])):
            cosines = " ".join(f"{c:+.2f}" for c in spread["cosine"][i])
            typer.echo(f"  [{i}] {path}: step {norm:.3f}, cosine to [0..{len(models) - 1}]: {cosines}")
    typer.echo(f"wrote {out}: the mean of {len(payload['averaged_from'])} models")


def _eval_planners(given: list[str]) -> list[str]:
    from ncm_cli.config import compose

    planners = list(compose([o for o in given if not o.lstrip("+~").startswith("planner.")]).eval.planners)
    if not planners:
        raise NcmError("eval.planners is empty; name the planners with planner=a,b")
    return [str(p) for p in planners]


def _resume_overrides(given: list[str], command: str) -> tuple[Path | None, list[str]]:
    """``resume=<dir>``: the run dir and the overrides it was started with (its ``out=`` kept)."""
    from ncm_cli.experiments import runio
    from ncm_cli.experiments.evaluate import split_sweep

    resume, given = split_sweep(given, "resume")
    if not resume:
        return None, given
    if given:  # they would be ignored: a resumed run keeps the settings its episodes were run with
        raise NcmError(f"resume= continues a run with its own settings; drop {' '.join(given)!r} (only --jobs may change)")
    run_dir = Path(resume[0])
    spec = runio.load_run_spec(run_dir, command)
    recorded = [o for o in spec["overrides"] if not o.startswith("out=")]
    if command == "eval" and not any(o.startswith("planner=") for o in recorded):
        recorded.append("planner=coscan")  # a run from before eval.planners ran the config's default planner
    if command == "ablate" and not any(o.startswith("ablate=") for o in recorded):
        recorded.append("ablate=bundled")  # a run from before conf/ablate/ ablated the planner as configured
    return run_dir, recorded + [f"out={run_dir}"]


def _default_scenes(given: list[str], scenes: str | None) -> list[str]:
    """The command's own scene set (None: the config's ``scenes``) unless the user named one;
    ``scene=X`` means just that scene, not the default set."""
    if any(o.startswith("scenes=") for o in given):
        return given
    if any(o.startswith("scene=") for o in given):
        return given + ["scenes=null"]
    return given if scenes is None else given + [f"scenes={scenes}"]


@app.command("ablate")
def ablate_command(
    overrides: Optional[List[str]] = OVERRIDES,
    robots: Optional[int] = typer.Option(None, "--robots", "-n", help="Robots per episode."),
    seed: Optional[int] = typer.Option(None, "--seed", help="First seed."),
    episodes: Optional[int] = typer.Option(None, "--episodes", "-e", help="Seeds per scene."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Run directory (default runs/ablate/<time>)."),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", help="Parallel worker processes."),
    cfg_only: bool = CFG_OPT,
) -> None:
    """Evaluate planner=ncm against its ablations (the paper's Table 4) on held-out scenes.

    By default one bundled model per variant, all from one recipe (conf/ablate/same_recipe.yaml);
    `ablate=bundled` ablates the planner as configured (planner.checkpoint=<your model>).
    `ncm ablate affinity=geodesic` (or history=false, obstacle_resistance=false) runs the full
    model and that variant only; with no such argument, the variants of `ablate.variants`.
    `resume=<run dir>` continues an interrupted run.
    """
    from ncm_cli.config import compose, group_choices, override_key, to_yaml
    from ncm_cli.experiments.ablate import (SELECTOR_KEYS, ablate_variants, check_full_model, run_ablate,
                                            split_selectors, variant_configs)

    given = _option_overrides(robots=robots, seed=seed, episodes=episodes, out=out) + list(overrides or [])
    run_dir, given = _resume_overrides(given, "ablate")
    named, rest = split_selectors(given)
    for item in rest:
        key = override_key(item)
        if key == "planner" and item != "planner=ncm":
            raise NcmError("ncm ablate evaluates planner=ncm and its variants; use ncm eval for other planners")
        if key in {f"planner.{k}" for k in SELECTOR_KEYS}:
            raise NcmError(f"{key} would change the full model too; name the variant as {key.split('.', 1)[1]}=... instead")
    rest = [o for o in rest if o != "planner=ncm"]
    probe = compose(rest + ["planner=ncm"])
    if run_dir is None:  # the run keeps its scene set and its models even if conf/ changes before a resume
        given = _default_scenes(given, str(probe.ablate.scenes))
        rest = _default_scenes(rest, str(probe.ablate.scenes))
        if not any(o.startswith("ablate=") for o in rest):  # the default set, by the name its file gives
            if str(probe.ablate.name) not in group_choices("ablate"):
                raise NcmError(f"ablate.name={probe.ablate.name} names no file of conf/ablate/; it must be its file's name")
            given, rest = given + [f"ablate={probe.ablate.name}"], rest + [f"ablate={probe.ablate.name}"]
    base = compose(rest + ["planner=ncm"] + ([f"jobs={jobs}"] if jobs is not None else []))
    _validate(base)
    check_full_model(base, rest)
    variants = ablate_variants(base, named)
    configs, skipped = variant_configs(base, variants)
    if cfg_only:
        typer.echo("\n---\n".join(to_yaml(c) for c in configs), nl=False)
        raise typer.Exit(0)
    run_ablate(base, variants, configs, skipped, overrides=given, run_dir=run_dir, resuming=run_dir is not None)


def _int_list(cfg: DictConfig, key: str) -> list[int]:
    from omegaconf import ListConfig

    value = OmegaConf.select(cfg, key)
    if not isinstance(value, ListConfig) or not len(value) or any(
        not isinstance(n, int) or isinstance(n, bool) or n < 1 for n in value
    ):
        raise NcmError(f"{key} must be a list of integers >= 1, e.g. {key}=[2,5,9]; got {value!r}")
    return sorted(set(int(n) for n in value))


def _name_list(cfg: DictConfig, key: str) -> list[str]:
    from omegaconf import ListConfig

    value = OmegaConf.select(cfg, key)
    if not isinstance(value, ListConfig) or not len(value):
        raise NcmError(f"{key} must be a list of planner names, e.g. {key}=[ncm,coscan]; got {value!r}")
    return [str(v) for v in value]


@app.command("generalize")
def generalize_command(
    overrides: Optional[List[str]] = OVERRIDES,
    seed: Optional[int] = typer.Option(None, "--seed", help="First seed."),
    episodes: Optional[int] = typer.Option(None, "--episodes", "-e", help="Seeds per scene."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Run directory (default runs/generalize/<time>)."),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", help="Parallel worker processes."),
    cfg_only: bool = CFG_OPT,
) -> None:
    """Evaluate planners with other team sizes than the model was trained with (paper Table 5).

    Robot counts come from `generalize.robots` (e.g. generalize.robots=[2,9]), planners from
    `generalize.planners` or `planner=ncm,coscan`. `resume=<run dir>` continues a run.
    """
    from ncm_cli.config import compose, to_yaml
    from ncm_cli.experiments import runio
    from ncm_cli.experiments.evaluate import split_sweep
    from ncm_cli.experiments.generalize import run_generalize, subrun_dir

    given = _option_overrides(seed=seed, episodes=episodes, out=out) + list(overrides or [])
    resume_dir, given = _resume_overrides(given, "generalize")
    if any(o.startswith("robots=") for o in given):
        raise NcmError("ncm generalize sweeps robot counts: give them as generalize.robots=[2,5,9], not robots=")
    planners, rest = split_sweep(given, "planner")
    probe = compose(rest)
    planners = planners or _name_list(probe, "generalize.planners")
    counts = _int_list(probe, "generalize.robots")
    rest = _default_scenes(rest, str(probe.generalize.scenes))
    run_dir = resume_dir or (Path(probe.out) if probe.out else runio.default_run_dir("generalize"))
    rest = [o for o in rest if not o.startswith("out=")]
    extra = [f"jobs={jobs}"] if jobs is not None else []
    configs = {n: _sweep_configs(planners, rest + extra + [f"robots={n}", f"out={subrun_dir(run_dir, n)}"])
               for n in counts}
    if cfg_only:
        typer.echo("\n---\n".join(to_yaml(c) for cs in configs.values() for c in cs), nl=False)
        raise typer.Exit(0)
    saved = [f"planner={','.join(planners)}", *rest, f"generalize.robots=[{','.join(map(str, counts))}]"]
    run_generalize(configs, overrides=saved, run_dir=run_dir, resuming=resume_dir is not None)


@app.command("compare")
def compare_command(
    runs: List[Path] = typer.Argument(..., help="Directories of ncm eval runs (their episodes.csv)."),
    baseline: str = typer.Option("coscan", "--baseline", "-b", help="The planner every other one is paired with."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Also write the tables as markdown here."),
    as_json: bool = typer.Option(False, "--json", help="One JSON object on stdout instead of tables."),
) -> None:
    """Planners of one or more eval runs against a baseline on the same episodes: steps ratio
    per size bin, coverage gap, steps after 95 % coverage, and the mean ratio (the selection score)."""
    from ncm_cli.experiments.compare import compare_markdown, compare_runs

    result = compare_runs(list(runs), baseline)
    _emit_report(result, compare_markdown(result), out, as_json)


def _emit_report(result: dict, text: str, out: Optional[Path], as_json: bool) -> None:
    """A report command's output: the markdown to ``out`` when given, then JSON or the rendered table."""
    import json

    from rich.console import Console
    from rich.markdown import Markdown

    from ncm_cli.experiments import runio

    if out is not None:
        runio.atomic_write_text(out, text)
    if as_json:
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        Console(width=max(Console().width, 130)).print(Markdown(text))


@app.command("table")
def table_command(
    runs: List[Path] = typer.Argument(..., help="Directories of ncm eval runs (their episodes.csv)."),
    scenes: Optional[str] = typer.Option(None, "--scenes", help="Only episodes whose scene spec matches this shell pattern."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Also write the table as markdown here."),
    as_json: bool = typer.Option(False, "--json", help="One JSON object on stdout instead of the table."),
) -> None:
    """The paper's Tables 1-2 layout from one or more eval runs: a row per planner, a column per
    size bin and one over all episodes, mean steps (mean coverage) and completions."""
    from ncm_cli.experiments.tables import paper_table, table_markdown

    table = paper_table(list(runs), scenes)
    _emit_report(table, table_markdown(table), out, as_json)


@app.command("plot")
def plot_command(
    run: Path = typer.Argument(..., help="A run directory of ncm train (metrics.csv, warmstart.csv) or ncm eval (episodes.csv)."),
    overrides: Optional[List[str]] = OVERRIDES,
) -> None:
    """Draw a run's figures again from its files (training and warm-start curves, coverage and per-bin figures)."""
    from rich.console import Console

    from ncm_cli.experiments.replot import replot

    for path in replot(run, _compose(overrides), Console(stderr=True)):
        typer.echo(f"wrote {path}")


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
    robots: Optional[int] = typer.Option(
        None, "--robots", help="Team size; other than bench.robots: a large-team run on the grid (bench_team)."),
    as_json: bool = BENCH_JSON,
    profile: Optional[Path] = typer.Option(
        None, "--profile", help="Also run under cProfile: stats to this file, the top functions on stderr."),
) -> None:
    """End-to-end robot-steps per second and global planning ms per planner."""
    from ncm_cli.experiments.bench import bench_episode_cli, profiled

    cfg = _compose(overrides)
    run = lambda: bench_episode_cli(cfg, steps=steps, as_json=as_json, robots=robots)  # noqa: E731
    run() if profile is None else profiled(run, profile)


@bench_app.command("plan")
def bench_plan_command(
    overrides: Optional[List[str]] = OVERRIDES,
    as_json: bool = BENCH_JSON,
) -> None:
    """Global planning ms of NeuralCoMapping (network alone and with FMM fields) and CoScan."""
    from ncm_cli.ans.bench import ans_timers
    from ncm_cli.ncm.bench import bench_plan_cli

    cfg = _compose(["planner=ncm"] + list(overrides or []))
    bench_plan_cli(cfg, as_json, extra=ans_timers)


@bench_app.command("learn")
def bench_learn_command(
    overrides: Optional[List[str]] = OVERRIDES,
    as_json: bool = BENCH_JSON,
) -> None:
    """PPO update cost: the actor's forward + backward ms per decision on large late-episode graphs."""
    from ncm_cli.train.bench import bench_learn_cli

    cfg = _compose(["planner=ncm"] + list(overrides or []))
    bench_learn_cli(cfg, as_json)


@bench_app.command("stages")
def bench_stages_command(
    overrides: Optional[List[str]] = OVERRIDES,
    stage: Optional[List[str]] = typer.Option(
        None, "--stage", help="Only this stage (repeatable): frontiers, local_planner, mapping, scene."),
    as_json: bool = BENCH_JSON,
) -> None:
    """Per-call cost of frontier extraction, local planning, mapping and scene / start placement, each against its target."""
    from ncm_cli.experiments.bench_stages import bench_stages_cli

    cfg = _compose(overrides)
    bench_stages_cli(cfg, as_json, stage)


CONVERSION_ERRORS = ("invalid literal for int()", "could not convert string to float")


def _terminate(signum, frame) -> None:
    # SIGTERM (kill, a batch scheduler) and Ctrl-C stop alike: runs say how to resume. The flag it
    # sets survives code that swallows the interrupt; inside an episode it waits for the next step.
    stop.on_signal()


def _stop_handlers() -> dict:
    """Route SIGTERM, and SIGINT where Python's own handler has it, through ``_terminate``;
    returns the handlers to put back. An ignored SIGINT (a background job of a shell) stays
    ignored. Python's Ctrl-C handler raises wherever the main thread is, and inside numba's
    loading of a compiled function that once ended a run with a segmentation fault."""
    previous = {signal.SIGTERM: signal.getsignal(signal.SIGTERM)}
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        previous[signal.SIGINT] = signal.default_int_handler
    for signum in previous:
        signal.signal(signum, _terminate)
    return previous


def main(argv: Optional[List[str]] = None) -> None:
    """Entry point: bad input -> one line on stderr and exit 2, never a traceback."""
    from ncm_cli.experiments import runio

    runio.COMMAND_LINE[:] = ["ncm", *(sys.argv[1:] if argv is None else argv)]
    stop.clear()  # a request left by library use in this process (run_eval called directly) is not this call's
    previous = _stop_handlers()
    try:
        _main(argv, previous)
    finally:  # ncm called in-process (a notebook, the tests) leaves the caller as it was
        try:
            for signum, handler in reversed(previous.items()):  # SIGINT first: a Ctrl-C now is the caller's
                signal.signal(signum, handler)
        finally:
            stop.clear()  # a Ctrl-C that stopped this call must not stop the next one


def _main(argv, routed: dict) -> None:
    try:
        result = app(args=argv, standalone_mode=False)
    except NcmError as exc:
        typer.echo(f"ncm: error: {exc}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    except RunAborted as exc:
        typer.echo(f"ncm: error: {exc}", err=True)
        sys.exit(EXIT_RUN_ABORTED)
    except ValueError as exc:
        # Config values reach the code through int() / float(): a word where a number belongs
        # (`train.bench.repeats=abc`) is bad input, not a bug.
        if not str(exc).startswith(CONVERSION_ERRORS):
            raise
        typer.echo(f"ncm: error: a config value is not a number ({exc}); check the overrides", err=True)
        sys.exit(EXIT_BAD_INPUT)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.TyperException as exc:  # usage errors: unknown option, missing argument, ...
        if "NoArgsIsHelp" in type(exc).__name__:
            typer.echo(exc.format_message())
            sys.exit(0)
        typer.echo(f"ncm: error: {exc.format_message()}", err=True)
        sys.exit(EXIT_BAD_INPUT if exc.exit_code in (0, 1, 2) else exc.exit_code)
    except BaseException as exc:
        # Ctrl-C, SIGTERM, or an error a C extension raised because the interrupt landed inside it.
        if not (isinstance(exc, typer.Abort) or stop.is_interrupt(exc)):
            raise
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        if signal.SIGINT in routed:  # a second Ctrl-C while the run winds down acts at once
            signal.signal(signal.SIGINT, signal.default_int_handler)
        typer.echo("ncm: interrupted", err=True)
        sys.exit(130)
    sys.exit(result if isinstance(result, int) else 0)


if __name__ == "__main__":
    main()
