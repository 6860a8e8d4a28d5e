"""``ncm table``: planners of several eval runs in the paper's Tables 1-2 layout."""

from __future__ import annotations

import json

import pytest

from ncm_cli.errors import NcmError
from ncm_cli.experiments.tables import paper_table, table_markdown
from tests.test_cli import assert_one_line_error, ncm
from tests.test_compare import _row, _run


def _cap(row, coverage):
    """``row`` as an episode that stopped at its step cap."""
    return {**row, "done_reason": "max_steps", "coverage": coverage}


def test_planners_of_several_runs_share_one_table_in_the_papers_order(tmp_path):
    classical = _run(tmp_path, "classical", [
        _row("ncm", "procedural:small:1", "small", 0, 90),
        _row("coscan", "procedural:small:1", "small", 0, 100),
        _row("coscan", "procedural:large:1", "large", 0, 1000, coverage=0.990),
        _row("ncm", "procedural:large:1", "large", 0, 800),
    ])
    learned = _run(tmp_path, "learned", [
        _row("ans-cen", "procedural:small:1", "small", 0, 80),  # fewer steps, but below: not complete
        _cap(_row("ans-cen", "procedural:large:1", "large", 0, 4000), 0.40),
    ])
    table = paper_table([classical, learned])
    assert table["columns"] == ["small", "large", "all"]
    assert [r["name"] for r in table["rows"]] == ["CoScan", "ANS-Cen", "NeuralCoMapping"]
    coscan, ans, ours = table["rows"]
    assert coscan["cells"]["large"]["coverage_pct"] == pytest.approx(99.0)
    assert coscan["cells"]["all"]["steps"] == pytest.approx(550.0)  # mean over every episode
    assert ans["cells"]["large"]["complete"] == 0 and ans["cells"]["small"]["complete"] == 1
    # ANS-Cen has the fewest steps on small, but one of its episodes in `all` did not complete.
    assert ans["best"] == ["small"] and ours["best"] == ["large", "all"]
    text = table_markdown(table)
    assert "| ANS-Cen | **80.0** (99.5 %) | 4000.0 (40.0 %) [0/1] | 2040.0 (69.8 %) [1/2] |" in text
    assert "| NeuralCoMapping | 90.0 (99.5 %) | **800.0** (99.5 %) | **445.0** (99.5 %) |" in text


def test_an_episode_given_twice_is_an_error(tmp_path):
    a = _run(tmp_path, "a", [_row("coscan", "procedural:small:1", "small", 0, 100)])
    b = _run(tmp_path, "b", [_row("coscan", "procedural:small:1", "small", 0, 100)])
    with pytest.raises(NcmError, match="in both a and b"):
        paper_table([a, b])


def test_team_sizes_do_not_mix(tmp_path):
    a = _run(tmp_path, "a", [_row("coscan", "procedural:small:1", "small", 0, 100),
                             {**_row("coscan", "procedural:small:1", "small", 0, 60), "robots": 5}])
    with pytest.raises(NcmError, match="3 robots on grid, 5 robots on grid"):
        paper_table([a])


def test_scenes_pattern_selects_episodes(tmp_path):
    run = _run(tmp_path, "mixed", [_row("coscan", "../shared/scenes/ipa/lab_ipa.yaml", "middle", 0, 700),
                                   _row("coscan", "procedural:mp3d-large:0", "mp3d-large", 0, 3000)])
    table = paper_table([run], scenes="*/ipa/*")
    assert table["columns"] == ["middle", "all"] and table["episodes"] == 1


def test_cli_writes_json_and_markdown_and_names_bad_input_in_one_line(tmp_path):
    run = _run(tmp_path, "both", [_row("coscan", "procedural:small:1", "small", 0, 100),
                                  _row("greedy", "procedural:small:1", "small", 0, 150)])
    proc = ncm("table", str(run), "--json", "--out", str(tmp_path / "t.md"))
    assert proc.returncode == 0, proc.stderr
    assert [r["name"] for r in json.loads(proc.stdout)["rows"]] == ["Greedy", "CoScan"]
    assert "| CoScan | **100.0** (99.5 %) | **100.0** (99.5 %) |" in (tmp_path / "t.md").read_text()
    assert_one_line_error(ncm("table", str(tmp_path / "nope")), "holds no episodes.csv")
    assert_one_line_error(ncm("table", str(run), "--scenes", "ipa*"), "no episodes matching --scenes")


@pytest.mark.parametrize("planner", ["greedy", "voronoi", "mtsp", "coscan", "ans_cen", "ans_decen", "ncm"])
def test_every_paper_planner_is_named_by_the_label_its_episodes_carry(planner):
    from ncm_cli.config import compose
    from ncm_cli.experiments.tables import PAPER_NAMES
    from ncm_cli.planners.registry import planner_label

    assert planner_label(compose([f"planner={planner}"]).planner) in PAPER_NAMES
