"""``ncm bench stages``: the speed targets of the stages, measured and reported, never asserted."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ncm_cli.config import compose
from ncm_cli.errors import NcmError

# Few calls of each, a small scene, no real map: seconds, on any checkout.
SMALL = ["bench.stages.frontiers.repeats=1", "bench.stages.frontiers.checks=2", "bench.stages.local_planner.steps=30",
         "bench.stages.mapping.repeats=1", "bench.stages.scene.seeds=1", "bench.stages.scene.bins=[small]",
         "bench.stages.scene.rosmap=null", "bench.stages.scene.starts_robots=[500]"]
FIGURES = {
    "frontiers": {"extract_ms", "is_frontier_us"},
    "local_planner": {"ms_per_step"},
    "mapping": {"update_ms_per_robot"},
    "scene": {"procedural_load_s", "too_many_robots_s"},
}


def test_bench_stages_json_reports_every_figure_with_its_target():
    proc = subprocess.run([sys.executable, "-m", "ncm_cli.cli", "bench", "stages", "--json", *SMALL],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)  # stdout is exactly one JSON object
    assert set(result) == {*FIGURES, "summary", "host"}
    targets = compose().bench.stages
    for stage, figures in FIGURES.items():
        assert set(result[stage]) == figures | {"setup"}
        for name in figures:
            figure = result[stage][name]
            assert set(figure) == {"value", "cpu", "target", "met"}
            assert figure["value"] >= 0 and figure["cpu"] >= 0 and isinstance(figure["met"], bool)
    assert result["frontiers"]["extract_ms"]["target"] == targets.frontiers.target_ms
    assert result["mapping"]["update_ms_per_robot"]["target"] == targets.mapping.target_ms
    # The setups ran as configured: the work done, not the time it took.
    assert result["frontiers"]["setup"]["map_cells"] == 600 and result["frontiers"]["setup"]["nodes"] > 0
    assert result["local_planner"]["setup"]["calls"] == 30 and result["local_planner"]["setup"]["fmm_fields"] >= 1
    assert result["mapping"]["setup"]["robots"] == 3 and result["mapping"]["setup"]["explored_m2"] > 0
    assert result["scene"]["setup"]["procedural_scenes"] == 1 and result["scene"]["setup"]["starts_refused"] == [500]
    summary = result["summary"]
    assert summary["figures"] == 6 and summary["met"] + len(summary["missed"]) == 6
    assert set(summary["missed"]) <= {f"{s}.{f}" for s, fs in FIGURES.items() for f in fs}


def test_bench_stages_runs_one_stage_and_refuses_unknown_ones():
    from ncm_cli.experiments.bench_stages import bench_stages

    cfg = compose(SMALL)
    result = bench_stages(cfg, ["mapping"])
    assert set(result) == {"mapping", "summary"} and result["summary"]["figures"] == 1
    with pytest.raises(NcmError, match="unknown stage planning"):
        bench_stages(cfg, ["planning"])
    with pytest.raises(NcmError, match="bench.stages.mapping.repeats"):
        bench_stages(compose([*SMALL, "bench.stages.mapping.repeats=0"]), ["mapping"])
