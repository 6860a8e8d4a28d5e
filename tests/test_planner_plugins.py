"""Users' planners: `planner=custom planner.target=module:Class`, entry points, bad targets.

The example of docs/planner-api.md is cut out of the document and run as it is, so the
document cannot drift from what works."""

from __future__ import annotations

import csv
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ncm_cli.config import compose
from ncm_cli.errors import NcmError
from ncm_cli.planners import make_planner, planner_label

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "planner-api.md"
SHORT = ["sim=grid", "episode.max_steps_base=120", "episode.max_steps_per_m2=0", "log.mcap=false"]


def doc_example() -> str:
    """The first python block after the '## A complete example' heading."""
    text = DOC.read_text()
    section = text.split("## A complete example", 1)[1]
    match = re.search(r"```python\n(.*?)```", section, flags=re.S)
    assert match, "docs/planner-api.md lost its example"
    return match.group(1)


def ncm(*args: str, pythonpath: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(pythonpath), str(REPO)]))
    return subprocess.run(
        [sys.executable, "-m", "ncm_cli.cli", *args], capture_output=True, text=True, timeout=600, cwd=cwd, env=env
    )


@pytest.fixture
def plugin_dir(tmp_path: Path) -> Path:
    (tmp_path / "my_planners.py").write_text(doc_example())
    return tmp_path


def test_the_documented_example_runs_through_ncm_eval_beside_coscan(plugin_dir, tmp_path):
    out = tmp_path / "run"
    proc = ncm(
        "eval", "planner=custom,coscan", "planner.target=my_planners:SpreadOut", "+planner.spread_m=4",
        "scene=procedural:small:0", "--episodes", "2", "--out", str(out), *SHORT,
        pythonpath=plugin_dir, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    with open(out / "episodes.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    planners = sorted({r["planner"] for r in rows})
    assert planners == ["SpreadOut", "coscan"], planners
    ours = [r for r in rows if r["planner"] == "SpreadOut"]
    assert len(ours) == 2 and all(int(r["plans"]) > 0 for r in ours)
    assert all(float(r["coverage"]) > 0.3 for r in ours)  # it really explores
    assert "SpreadOut" in (out / "summary.md").read_text()
    assert "spread_m: 4" in (out / "config.yaml").read_text()


def test_the_same_seed_repeats_a_custom_planner_episode(plugin_dir, monkeypatch):
    from ncm_cli.episode import run_episode

    monkeypatch.syspath_prepend(str(plugin_dir))
    cfg = compose(["planner=custom", "planner.target=my_planners:SpreadOut", "scene=procedural:small:1", *SHORT])
    first, second = (run_episode(cfg, cfg.scene, seed=3) for _ in range(2))
    assert (first.steps, first.coverage, first.path_length_m) == (second.steps, second.coverage, second.path_length_m)


@pytest.mark.parametrize(
    "target, message",
    [
        (None, "planner=custom needs planner.target=module:Class"),
        ("no_such_module_xyz:Planner", "cannot import 'no_such_module_xyz'"),
        ("my_planners:Missing", "has no attribute 'Missing'"),
        ("my_planners:NotAPlanner", "is not a subclass of ncm_cli.planners.GlobalPlanner"),
        ("my_planners:Unfinished", "does not implement plan"),
        ("no-such-entry-point", "neither module:Class nor an 'ncm.planners' entry point"),
    ],
)
def test_a_bad_target_is_one_line(plugin_dir, monkeypatch, target, message):
    (plugin_dir / "my_planners.py").write_text(
        doc_example()
        + textwrap.dedent(
            """
            class NotAPlanner:
                pass


            class Unfinished(GlobalPlanner):
                pass
            """
        )
    )
    monkeypatch.syspath_prepend(str(plugin_dir))
    sys.modules.pop("my_planners", None)
    overrides = ["planner=custom"] + ([f"planner.target={target}"] if target else [])
    with pytest.raises(NcmError, match=re.escape(message)):
        make_planner(compose(overrides).planner)


def test_a_bad_target_stops_ncm_eval_with_exit_2_before_any_episode(tmp_path):
    out = tmp_path / "run"
    proc = ncm(
        "eval", "planner=custom", "planner.target=no_such_module_xyz:Planner", "scene=procedural:small:0",
        "--out", str(out), *SHORT, pythonpath=tmp_path, cwd=tmp_path,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no_such_module_xyz" in lines[0] and "Traceback" not in proc.stderr
    assert not (out / "episodes.csv").exists()


def test_an_error_inside_the_users_module_is_reported_not_raised(tmp_path, monkeypatch):
    (tmp_path / "broken_planners.py").write_text("raise RuntimeError('half-written module')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(NcmError, match="RuntimeError: half-written module"):
        make_planner(compose(["planner=custom", "planner.target=broken_planners:X"]).planner)


def test_an_entry_point_name_resolves_to_its_class(plugin_dir, monkeypatch):
    from importlib.metadata import EntryPoint

    import ncm_cli.planners.registry as registry

    monkeypatch.syspath_prepend(str(plugin_dir))
    fake = [EntryPoint(name="spread-out", value="my_planners:SpreadOut", group=registry.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(registry, "entry_points", lambda group: fake if group == registry.ENTRY_POINT_GROUP else [])
    cfg = compose(["planner=custom", "planner.target=spread-out"]).planner
    assert type(make_planner(cfg)).__name__ == "SpreadOut"
    assert planner_label(cfg) == "spread-out"
    with pytest.raises(NcmError, match=r"\(spread-out\)"):
        make_planner(compose(["planner=custom", "planner.target=spread_out"]).planner)
