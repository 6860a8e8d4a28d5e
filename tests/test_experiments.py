"""`ncm ablate` and `ncm generalize`: end to end on a small procedural scene."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from _procs import start_ncm, terminate_once_started
from ncm_cli.config import compose
from ncm_cli.errors import NcmError
from ncm_cli.experiments.evaluate import run_eval
from ncm_cli.ncm.io import save_model
from ncm_cli.ncm.planner import actor_from_cfg

FAST = ["sim=grid", "scenes=procedural:small:0", "log.mcap=false"]


def ncm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ncm_cli.cli", *args], capture_output=True, text=True, timeout=600)


def rows_of(run_dir: Path) -> list[dict]:
    with open(run_dir / "episodes.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def test_ablate_compares_one_bundled_model_per_variant_by_default():
    proc = ncm("ablate", *FAST, "--cfg")  # composes every variant and loads its model
    assert proc.returncode == 0, proc.stderr
    configs = [compose_yaml(part) for part in proc.stdout.split("\n---\n")]
    planners = {c["planner"]["label"]: c["planner"] for c in configs}
    assert set(planners) == {"ncm", "ncm-geodesic", "ncm-no-resistance", "ncm-correlation", "ncm-no-history"}
    assert planners["ncm"]["checkpoint"] == planners["ncm-no-resistance"]["checkpoint"] == "bundled:ablation_full"
    assert planners["ncm-correlation"]["checkpoint"] == "bundled:ablation_correlation"
    assert planners["ncm-no-history"]["checkpoint"] == "bundled:ablation_no_history"


def test_every_ablation_set_is_named_as_its_file():
    from ncm_cli.config import config_dir, group_choices

    # A run records its set by this name, and a resume composes the file of that name.
    for choice in group_choices("ablate"):
        assert compose(["planner=ncm", f"ablate={choice}"]).ablate.name == choice, config_dir() / "ablate"


def compose_yaml(text: str) -> dict:
    import yaml

    return yaml.safe_load(text)


def yaml_of(path: Path) -> dict:
    return compose_yaml(path.read_text())


def test_ablate_bundled_runs_the_variants_that_have_a_model_and_names_the_others(tmp_path):
    out = tmp_path / "ablate"
    proc = ncm("ablate", "ablate=bundled", *FAST, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = rows_of(out)
    assert {r["planner"] for r in rows} == {"ncm", "ncm-geodesic", "ncm-no-resistance"}
    result = json.loads((out / "ablation.json").read_text())
    by_variant = {v["variant"]: v for v in result["variants"]}
    assert set(by_variant) == {"full", "geodesic", "no-resistance"}
    steps = {r["planner"]: float(r["steps"]) for r in rows}
    full = steps["ncm"]
    for variant in by_variant.values():
        assert variant["steps"] == steps[variant["planner"]]
        assert variant["steps_change_pct_vs_full"] == pytest.approx((variant["steps"] - full) / full * 100.0)
    assert by_variant["geodesic"]["paper_steps_change_pct_vs_full"] == pytest.approx((785.5 - 661.7) / 661.7 * 100.0)
    skipped = " ".join(result["skipped"])
    assert "ncm train planner.affinity=correlation" in skipped and "ncm train planner.history=false" in skipped
    assert "| geodesic |" in (out / "ablation.md").read_text()


def test_the_ablation_table_gives_each_change_a_paired_bootstrap_error():
    from ncm_cli.experiments.ablate import Variant, ablation_table

    def row(planner, scene, steps):
        return {"planner": planner, "scene": scene, "scene_spec": scene, "seed": 0, "robots": 3, "sim": "grid",
                "steps": steps, "coverage": 0.99, "done_reason": "complete", "size_bin": "mp3d-small",
                "plan_ms_mean": 1.0}

    full = [100.0, 300.0, 900.0, 500.0]
    rows = [row("ncm", f"s{i}", v) for i, v in enumerate(full)]
    rows += [row("ncm-geodesic", f"s{i}", 1.1 * v) for i, v in enumerate(full)]  # 10 % slower on every scene
    rows += [row("ncm-no-history", f"s{i}", v + d) for i, (v, d) in enumerate(zip(full, (50, -40, 90, -20)))]
    variants = [Variant("full", {}, True), Variant("geodesic", {"affinity": "geodesic"}, False),
                Variant("no-history", {"history": False}, False)]
    table = {t["variant"]: t for t in ablation_table(rows, variants, {})}
    assert table["geodesic"]["steps_change_pct_vs_full"] == pytest.approx(10.0)
    assert table["geodesic"]["steps_change_se_pct"] == pytest.approx(0.0, abs=1e-9)  # paired: no scene noise
    assert table["no-history"]["steps_change_pct_vs_full"] == pytest.approx(80 / 1800 * 100)
    assert table["no-history"]["steps_change_se_pct"] > 1.0
    assert ablation_table(rows[:1] + rows[4:5], variants[:2], {})[1]["steps_change_se_pct"] is None  # one episode
    # Episodes are resampled within their size bin: a sweep fixes each bin's count, so the spread
    # between bins (here +0 % in one, +20 % in the other, every episode alike within its bin) is no error.
    two_bins = []
    for i, (size_bin, full_steps, factor) in enumerate([("small", 100.0, 1.0)] * 2 + [("large", 1000.0, 1.2)] * 2):
        for planner, steps in (("ncm", full_steps), ("ncm-geodesic", factor * full_steps)):
            two_bins.append({**row(planner, f"b{i}", steps), "size_bin": size_bin})
    both = {t["variant"]: t for t in ablation_table(two_bins, variants[:2], {})}
    assert both["geodesic"]["steps_change_pct_vs_full"] == pytest.approx(400 / 2200 * 100)
    assert both["geodesic"]["steps_change_se_pct"] == pytest.approx(0.0, abs=1e-9)
    # Bins of one episode each are resampled together, so their spread is not lost either.
    singles = [two_bins[0], two_bins[1], two_bins[4], two_bins[5]]  # one small and one large scene
    assert ablation_table(singles, variants[:2], {})[1]["steps_change_se_pct"] > 1.0


def test_an_ablate_run_from_before_the_sets_resumes_as_ablate_bundled(tmp_path):
    import yaml

    from ncm_cli import cli

    # A run made before conf/ablate/ existed ablated the planner as configured: ablate=bundled.
    (tmp_path / "run.yaml").write_text(yaml.safe_dump({"command": "ablate", "overrides": [
        "out=x", "planner.checkpoint=mine.pt", "scenes=procedural:small:0"]}))
    _, recorded = cli._resume_overrides([f"resume={tmp_path}"], "ablate")
    assert recorded == ["planner.checkpoint=mine.pt", "scenes=procedural:small:0", "ablate=bundled", f"out={tmp_path}"]


def test_ablate_resumes_without_rerunning(tmp_path):
    out = tmp_path / "ablate"
    proc = ncm("ablate", "obstacle_resistance=false", "sim=grid", "scene=procedural:small:1", "log.mcap=false",
               "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "ablate=same_recipe" in yaml_of(out / "run.yaml")["overrides"]  # the default set, recorded
    before = (out / "episodes.csv").read_text()
    rows = rows_of(out)
    rows_kept = [r for r in rows if r["planner"] == "ncm"]
    (out / "episodes.csv").write_text(before.splitlines()[0] + "\n" + "\n".join(
        line for line in before.splitlines()[1:] if ",ncm," in line) + "\n")  # as if killed after one episode
    proc = ncm("ablate", f"resume={out}")
    assert proc.returncode == 0, proc.stderr
    assert "(1 already done)" in proc.stderr
    again = rows_of(out)
    assert [r for r in again if r["planner"] == "ncm"] == rows_kept
    assert {r["planner"] for r in again} == {"ncm", "ncm-no-resistance"}
    assert {r["scene_spec"] for r in again} == {"procedural:small:1"}


def test_ablate_runs_a_variant_once_its_checkpoint_is_given(tmp_path):
    model = tmp_path / "no_history.pt"
    save_model(actor_from_cfg(compose(["planner=ncm", "planner.history=false"]).planner), model)
    out = tmp_path / "ablate"
    proc = ncm("ablate", "ablate=bundled", "history=false", *FAST, f"ablate.variants.no-history.checkpoint={model}",
               "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert {r["planner"] for r in rows_of(out)} == {"ncm", "ncm-no-history"}
    # Named on the command line but without a fitting model: an error, not a silent skip.
    proc = ncm("ablate", "ablate=bundled", "affinity=correlation", *FAST, "--out", str(tmp_path / "bad"))
    assert proc.returncode == 2 and "ablate variant correlation needs its own model" in proc.stderr, proc.stderr
    assert "ncm train planner.affinity=correlation" in proc.stderr
    assert not (tmp_path / "bad").exists()  # nothing written before the checks pass


def test_generalize_runs_one_eval_per_team_size_and_resumes(tmp_path):
    out = tmp_path / "gen"
    args = ("generalize", "planner=coscan,ncm", "generalize.robots=[2,4]", *FAST, "--out", str(out))
    proc = ncm(*args)
    assert proc.returncode == 0, proc.stderr
    table = json.loads((out / "generalize.json").read_text())["rows"]
    assert {(r["robots"], r["planner"]) for r in table} == {(n, p) for n in (2, 4) for p in ("coscan", "ncm")}
    for n in (2, 4):
        rows = rows_of(out / f"robots-{n}")
        assert {int(r["robots"]) for r in rows} == {n}
        for r in rows:
            entry = next(t for t in table if t["robots"] == n and t["planner"] == r["planner"])
            assert entry["steps"] == float(r["steps"])
    before = {n: (out / f"robots-{n}" / "episodes.csv").read_text() for n in (2, 4)}
    proc = ncm("generalize", f"resume={out}")
    assert proc.returncode == 0, proc.stderr
    assert "(2 already done)" in proc.stderr
    assert {n: (out / f"robots-{n}" / "episodes.csv").read_text() for n in (2, 4)} == before


def test_one_sweep_cannot_hold_two_planners_with_the_same_label(tmp_path):
    configs = [compose(FAST + ["planner=greedy", "planner.label=x"]), compose(FAST + ["planner=coscan", "planner.label=x"])]
    with pytest.raises(NcmError, match="share the label"):
        run_eval(configs, overrides=[], run_dir=tmp_path, resuming=False)


def test_the_label_names_the_planner_in_results():
    from ncm_cli.episode import run_episode

    result = run_episode(compose(FAST + ["planner=greedy", "planner.label=greedy-test"]), "procedural:small:0", seed=0)
    assert result.planner == "greedy-test"
    assert np.isfinite(result.steps)


def test_summary_has_a_table_per_scene(tmp_path):
    out = tmp_path / "eval"
    proc = ncm("eval", "planner=greedy", "sim=grid", "scenes=procedural:small:2,10", "log.mcap=false",
               "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    scenes = json.loads((out / "summary.json").read_text())["scenes"]
    assert [s["scene_spec"] for s in scenes] == ["procedural:small:2", "procedural:small:10"]
    steps = {r["scene_spec"]: float(r["steps"]) for r in rows_of(out)}
    assert all(s["steps"] == steps[s["scene_spec"]] for s in scenes)
    assert "| procedural-small-10 | small | greedy | 1 |" in (out / "summary.md").read_text()


def test_sigterm_stops_parallel_workers_promptly(tmp_path):
    out = tmp_path / "run"
    proc = start_ncm("eval", "sim=grid", "planner=greedy", "scenes=procedural:mp3d-large:0-15",
                     "log.mcap=false", "--jobs", "2", "--out", str(out))  # 16 episodes: the signal lands mid-run
    # Waits for the exit under a hang guard far above a normal stop, not a timing bound.
    stderr, _ = terminate_once_started(proc, out, settle_s=2.0)
    assert proc.returncode == 130, stderr
    # It stopped on the signal, not at the end of the sweep: the episodes not yet run never ran,
    # and what it reports kept is what is on disk.
    kept = rows_of(out) if (out / "episodes.csv").is_file() else []
    assert len(kept) < 16, stderr
    assert f"interrupted: {len(kept)} episode(s) kept" in stderr.replace("\n", " ")
    assert "resume with" in stderr and "Traceback" not in stderr


def test_result_files_get_the_mode_of_any_new_file(tmp_path):
    import os
    import stat

    from ncm_cli.experiments import runio

    path = tmp_path / "summary.md"
    runio.atomic_write_text(path, "x")
    plain = tmp_path / "plain.md"
    plain.write_text("x")
    assert stat.S_IMODE(os.stat(path).st_mode) == stat.S_IMODE(os.stat(plain).st_mode)
