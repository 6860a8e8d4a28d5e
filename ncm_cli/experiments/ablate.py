"""``ncm ablate``: planner=ncm against its ablations (the paper's Table 4).

A variant is the learned planner with a few ``planner.*`` settings changed (``ablate.variants`` in
conf/ablate/). All variants run as one ``ncm eval`` sweep, labelled ``ncm`` (``full``) and
``ncm-<variant>``; then ``ablation.md`` / ``ablation.json`` give each variant's mean steps and
coverage over the whole scene set and its change in steps against ``full``, beside the paper's.

``ncm ablate affinity=geodesic`` (or ``history=false``, ``obstacle_resistance=false``, comma
lists allowed) runs ``full`` and just the variants named that way.

Variants that change the network (``affinity: correlation``, ``history: false``) need a model
trained with that setting. The default set (``conf/ablate/same_recipe.yaml``) names one bundled
model per variant, all trained by one recipe. ``ablate=bundled`` ablates the planner as
configured instead and skips those two, saying how to train one, until
``ablate.variants.<name>.checkpoint`` names it; a variant asked for by name without a model that
fits is an error.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from ncm_cli.config import override_key
from ncm_cli.errors import NcmError
from ncm_cli.experiments import plots, runio
from ncm_cli.experiments.compare import episode_key, pooled_ratio_se
from ncm_cli.experiments.evaluate import group_means, run_eval

SELECTOR_KEYS = ("affinity", "history", "obstacle_resistance")
BASELINE = "full"


@dataclass(frozen=True)
class Variant:
    name: str
    settings: dict  # planner.* key -> value
    explicit: bool  # named on the command line: no model is an error, not a skip

    @property
    def label(self) -> str:
        return "ncm" if self.name == BASELINE else f"ncm-{self.name}"


def split_selectors(overrides: list[str]) -> tuple[list[Variant] | None, list[str]]:
    """Pull ``affinity=...`` / ``history=...`` / ``obstacle_resistance=...`` out of ``overrides``:
    the variants they name (None: none named) and the other overrides."""
    named: list[Variant] = []
    rest: list[str] = []
    for item in overrides:
        key, eq, text = item.partition("=")
        if not eq or key not in SELECTOR_KEYS:
            rest.append(item)
            continue
        values = [v.strip() for v in text.split(",") if v.strip()]
        if not values:
            raise NcmError(f"{key}= needs at least one value")
        for value in dict.fromkeys(values):
            variant = Variant(f"{key}-{value}", {key: _parse(value)}, explicit=True)
            if variant not in named:
                named.append(variant)
    return (named or None), rest


def _parse(text: str):
    """A command-line value as Hydra reads the simple ones: true/false, numbers, else a string."""
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def ablate_variants(base: DictConfig, named: list[Variant] | None) -> list[Variant]:
    """The configured variants, or ``full`` + the ones named on the command line (a named one
    that the config also defines takes its name and checkpoint)."""
    configured = configured_variants(base)
    if named is None:
        return configured
    full = next(v for v in configured if v.name == BASELINE)
    out = [full]
    for variant in match_configured(named, configured):
        changes = {k: v for k, v in variant.settings.items() if k != "checkpoint"}
        if all(k in base.planner and base.planner[k] == v for k, v in changes.items()):
            raise NcmError(f"ablate variant {variant.name} is the full model itself (planner already has those settings)")
        out.append(variant)
    return out


def check_full_model(base: DictConfig, overrides: list[str]) -> None:
    """``planner.checkpoint=`` given where the full variant names its own model would be ignored."""
    given = [o for o in overrides if override_key(o) == "planner.checkpoint"]
    full = next(v for v in configured_variants(base) if v.name == BASELINE)
    if given and "checkpoint" in full.settings:
        raise NcmError(f"{given[0]} does not apply: the ablation set compares its own models "
                       f"(ablate.variants.full.checkpoint={full.settings['checkpoint']}); "
                       "add ablate=bundled to ablate the planner as configured")


def configured_variants(cfg: DictConfig) -> list[Variant]:
    variants = OmegaConf.to_container(cfg.ablate.variants, resolve=True)
    if not isinstance(variants, dict) or BASELINE not in variants:
        raise NcmError(f"ablate.variants must be a mapping that includes '{BASELINE}'")
    out = []
    for name, settings in variants.items():
        if settings is not None and not isinstance(settings, dict):
            raise NcmError(f"ablate.variants.{name} must be a mapping of planner settings, got {settings!r}")
        out.append(Variant(str(name), dict(settings or {}), explicit=name == BASELINE))
    return out


def match_configured(named: list[Variant], configured: list[Variant]) -> list[Variant]:
    """A variant named on the command line takes the name (and checkpoint) of the configured
    variant with the same settings: ``affinity=geodesic`` is ``geodesic``."""
    out = []
    for variant in named:
        same = [c for c in configured if c.name != BASELINE and
                {k: v for k, v in c.settings.items() if k != "checkpoint"} == variant.settings]
        out.append(Variant(same[0].name, same[0].settings, explicit=True) if same else variant)
    return out


def _train_hint(variant: Variant) -> str:
    settings = " ".join(f"planner.{k}={str(v).lower() if isinstance(v, bool) else v}"
                        for k, v in variant.settings.items() if k != "checkpoint")
    return (f"train one with `ncm train {settings}` and set "
            f"ablate.variants.{variant.name}.checkpoint=<run dir>")


def variant_configs(base: DictConfig, variants: list[Variant]) -> tuple[list[DictConfig], list[str]]:
    """One config per runnable variant, and a line per variant skipped for want of a model."""
    from ncm_cli.config_schema import check_values
    from ncm_cli.planners import make_planner

    configs, skipped = [], []
    for variant in variants:
        for key in variant.settings:
            if key not in base.planner:
                raise NcmError(f"ablate variant {variant.name}: planner.{key} is not a setting of planner=ncm")
            current, value = base.planner[key], variant.settings[key]
            if isinstance(current, bool) and not isinstance(value, bool):
                raise NcmError(f"ablate variant {variant.name}: planner.{key} takes true or false, got {value!r}")
        try:  # each setting against its annotation in conf/planner/ncm.yaml, as `planner.KEY=` would be
            check_values({"planner": dict(variant.settings)}, [f"planner.{key}" for key in variant.settings])
        except NcmError as exc:
            raise NcmError(f"ablate variant {variant.name}: {exc}") from None
        cfg = OmegaConf.merge(base, {"planner": {**variant.settings, "label": variant.label}})
        try:
            make_planner(cfg.planner)
        except NcmError as exc:
            waiting_for_a_model = "checkpoint" in variant.settings and variant.settings["checkpoint"] is None
            if waiting_for_a_model and not variant.explicit:
                skipped.append(f"{variant.name}: no model with these settings; {_train_hint(variant)}")
                continue
            if waiting_for_a_model:
                raise NcmError(f"ablate variant {variant.name} needs its own model: {_train_hint(variant)}") from None
            raise NcmError(f"ablate variant {variant.name}: {exc}") from None
        configs.append(cfg)
    return configs, skipped


def ablation_table(rows: list[dict], variants: list[Variant], paper_steps: dict) -> list[dict]:
    """Per variant that ran: means over all its episodes, the change in steps vs ``full``, and
    that change's bootstrap standard error over the episodes both ran (None below two)."""
    means = group_means(rows, lambda r: str(r["planner"]))
    full = means.get("ncm")
    full_rows = {episode_key(r): r for r in rows if str(r["planner"]) == "ncm"}
    paper_full = paper_steps.get(BASELINE)
    table = []
    for variant in variants:
        entry = means.get(variant.label)
        if entry is None:
            continue
        change = (entry["steps"] - full["steps"]) / full["steps"] * 100.0 if full else None
        pairs = [(r, full_rows[episode_key(r)]) for r in rows
                 if str(r["planner"]) == variant.label and episode_key(r) in full_rows]
        paper = paper_steps.get(variant.name)
        paper_change = (paper - paper_full) / paper_full * 100.0 if paper is not None and paper_full else None
        table.append({"variant": variant.name, "planner": variant.label, "settings": variant.settings, **entry,
                      "steps_change_pct_vs_full": change,
                      "steps_change_se_pct": None if variant.name == BASELINE else change_se(pairs),
                      "paper_steps_change_pct_vs_full": paper_change})
    return table


def change_se(pairs: list[tuple[dict, dict]]) -> float | None:
    """Bootstrap standard error (percentage points) of the change in mean steps over (variant,
    full) episode pairs, ``ncm compare``'s paired resampling within each size bin: 10 episodes of
    300-1,500 steps leave several points of noise, which a table of changes should say."""
    if len(pairs) < 2:
        return None
    bins: dict[str, list] = {}
    for pair in pairs:
        bins.setdefault(str(pair[1].get("size_bin", "")), []).append(pair)
    # A bin of one episode always resamples to itself and would add no error: such bins are
    # resampled together instead.
    single = [p for members in bins.values() if len(members) == 1 for p in members]
    strata = [members for members in bins.values() if len(members) > 1] + ([single] if single else [])
    return 100.0 * pooled_ratio_se(strata)


def _pct(value: float | None) -> str:
    return "" if value is None else f"{value:+.1f}%"


def ablation_markdown(table: list[dict], skipped: list[str]) -> str:
    lines = [
        "| variant | episodes | complete | coverage % | steps | change vs full (± bootstrap SE) | paper: change vs full |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in table:
        se = r.get("steps_change_se_pct")
        spread = "" if se is None else f" ± {se:.1f}"
        lines.append(
            f"| {r['variant']} | {r['episodes']} | {r['complete']} | {r['coverage_pct']:.1f} | {r['steps']:.1f} "
            f"| {_pct(r['steps_change_pct_vs_full'])}{spread} | {_pct(r['paper_steps_change_pct_vs_full'])} |"
        )
    if skipped:
        lines += ["", "Skipped:", *(f"- {line}" for line in skipped)]
    return "\n".join(lines) + "\n"


def run_ablate(base: DictConfig, variants: list[Variant], configs: list[DictConfig], skipped: list[str],
               overrides: list[str], run_dir: Path | None, resuming: bool) -> Path:
    """Run ``configs`` (from ``variant_configs``) as one sweep and write the ablation tables."""
    from rich.console import Console

    console = Console(stderr=True)
    for line in skipped:
        console.print(f"[yellow]skipped[/] {line}")
    run_dir = run_eval(configs, overrides=overrides, run_dir=run_dir, resuming=resuming, command="ablate")
    rows = runio.read_csv(run_dir / "episodes.csv")
    paper = {str(k): float(v) for k, v in OmegaConf.to_container(base.ablate.paper_steps, resolve=True).items()}
    table = ablation_table(rows, variants, paper)
    runio.write_json(run_dir / "ablation.json", {"variants": table, "skipped": skipped})
    text = ablation_markdown(table, skipped)
    runio.atomic_write_text(run_dir / "ablation.md", text)
    figures = plots.draw_safely("ablation figure", lambda: [plots.ablation_figure(
        table, rows, skipped, run_dir / plots.ABLATION_FIGURE, plots.PlotSettings.from_cfg(base))], console)
    if figures:
        images = plots.markdown_images(run_dir, [("mean steps of each variant against the full model", figures[0])])
        runio.atomic_write_text(run_dir / "ablation.md", images + "\n" + text)
    Console().print(_rich_table(table))
    console.print(f"wrote {run_dir / 'ablation.md'}, {run_dir / 'ablation.json'}" + "".join(f", {p}" for p in figures))
    return run_dir


def _rich_table(table: list[dict]):
    from rich.table import Table

    out = Table(title="ncm ablate: mean over all episodes")
    for column in ("variant", "episodes", "complete", "coverage %", "steps", "vs full", "± SE", "paper: vs full"):
        out.add_column(column, justify="left" if column == "variant" else "right", no_wrap=column == "variant")
    for r in table:
        se = r.get("steps_change_se_pct")
        out.add_row(
            r["variant"], str(r["episodes"]), str(r["complete"]), f"{r['coverage_pct']:.1f}", f"{r['steps']:.1f}",
            _pct(r["steps_change_pct_vs_full"]), "" if se is None else f"{se:.1f}", _pct(r["paper_steps_change_pct_vs_full"]),
        )
    return out
