"""``ncm compare``: candidates from several eval runs, paired with the baseline episode by episode."""

from __future__ import annotations

import json

import pytest

from ncm_cli.errors import NcmError
from ncm_cli.experiments import runio
from ncm_cli.experiments.compare import compare_runs
from tests.test_cli import assert_one_line_error, ncm

COLUMNS = ["scene", "size_bin", "planner", "robots", "seed", "sim", "steps", "coverage", "done_reason",
           "steps_to_95", "scene_spec"]


def _row(planner, spec, size_bin, seed, steps, coverage=0.995, to95=None):
    return {"scene": spec.replace(":", "-"), "size_bin": size_bin, "planner": planner, "robots": 3, "seed": seed,
            "sim": "grid", "steps": steps, "coverage": coverage, "done_reason": "complete",
            "steps_to_95": steps - 10 if to95 is None else to95, "scene_spec": spec}


def _run(tmp_path, name, rows):
    d = tmp_path / name
    d.mkdir()
    runio.write_csv(d / "episodes.csv", rows, COLUMNS)
    return d


def test_candidates_of_other_runs_are_paired_with_the_baseline_episode_by_episode(tmp_path):
    base = _run(tmp_path, "base", [
        _row("coscan", "procedural:small:1", "small", 0, 100, to95=80),
        _row("coscan", "procedural:small:2", "small", 0, 300, to95=250),
        _row("coscan", "procedural:large:1", "large", 0, 1000, coverage=0.990),
    ])
    cand = _run(tmp_path, "snap", [
        _row("ncm", "procedural:small:1", "small", 0, 90, to95=60),
        _row("ncm", "procedural:small:2", "small", 0, 250, to95=240),
        _row("ncm", "procedural:large:1", "large", 0, 1200, coverage=0.980),
        _row("ncm", "procedural:large:1", "large", 1, 700),  # seed 1: CoScan never ran it
    ])
    result = compare_runs([base, cand])
    (c,) = result["candidates"]
    assert c["candidate"] == "snap/ncm" and c["paired"] == 3 and c["unpaired"] == 1
    small, large = c["bins"]
    assert small["size_bin"] == "small" and large["size_bin"] == "large"
    assert small["ratio"] == pytest.approx(340 / 400)  # mean over mean, not a mean of ratios
    assert large["ratio"] == pytest.approx(1.2)
    assert c["score"] == pytest.approx((340 / 400 + 1.2) / 2)
    assert large["coverage_gap_pt"] == pytest.approx(-1.0)
    assert c["all"]["ratio"] == pytest.approx((90 + 250 + 1200) / (100 + 300 + 1000))
    assert c["all"]["episodes"] == 3 and c["all"]["complete"] == 3
    assert small["tail"] == pytest.approx((30 + 10) / 2) and small["baseline_tail"] == pytest.approx((20 + 50) / 2)
    assert 0 < c["score_se"] < 1
    # The bootstrap has its own fixed generator: the figure repeats.
    assert compare_runs([base, cand])["candidates"][0]["score_se"] == c["score_se"]


def test_a_run_with_both_planners_compares_within_itself(tmp_path):
    run = _run(tmp_path, "both", [_row("coscan", "procedural:small:1", "small", 0, 100),
                                  _row("greedy", "procedural:small:1", "small", 0, 150)])
    (c,) = compare_runs([run])["candidates"]
    assert c["candidate"] == "both/greedy" and c["score"] == pytest.approx(1.5)


def test_missing_baseline_is_an_error(tmp_path):
    run = _run(tmp_path, "only", [_row("ncm", "procedural:small:1", "small", 0, 100)])
    with pytest.raises(NcmError, match="baseline planner 'coscan'"):
        compare_runs([run])


def test_cli_prints_json_and_writes_markdown(tmp_path):
    run = _run(tmp_path, "both", [_row("coscan", "procedural:small:1", "small", 0, 100),
                                  _row("ncm", "procedural:small:1", "small", 0, 90)])
    proc = ncm("compare", str(run), "--json", "--out", str(tmp_path / "cmp.md"))
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["candidates"][0]["score"] == pytest.approx(0.9)
    assert "| small | 1 | 90.0 | 100.0 | 0.900 |" in (tmp_path / "cmp.md").read_text()


def test_cli_names_a_directory_without_episodes_in_one_line(tmp_path):
    assert_one_line_error(ncm("compare", str(tmp_path / "nope")), "holds no episodes.csv")


def test_two_candidates_are_compared_on_their_shared_episodes(tmp_path):
    base = _run(tmp_path, "base", [_row("coscan", f"procedural:small:{i}", "small", 0, 100 + 10 * i) for i in range(4)])
    a = _run(tmp_path, "a", [_row("ncm", f"procedural:small:{i}", "small", 0, 100 + 10 * i) for i in range(4)])
    b = _run(tmp_path, "b", [_row("ncm", f"procedural:small:{i}", "small", 0, 90 + 9 * i) for i in range(3)])
    result = compare_runs([base, a, b])
    (d,) = result["differences"]
    assert d["candidate"] == "b/ncm" and d["reference"] == "a/ncm" and d["episodes"] == 3
    assert d["delta"] == pytest.approx(-0.1)
    # b is a's episodes scaled by 0.9: the difference does not depend on which scenes are drawn.
    assert d["delta_se"] == pytest.approx(0.0, abs=1e-12)
