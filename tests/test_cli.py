"""The CLI shell: config composition, overrides, one-line errors with exit code 2."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from ncm_cli.config import compose, config_dir, group_choices
from ncm_cli.errors import NcmError


def ncm(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ncm_cli.cli", *args], capture_output=True, text=True, timeout=120, cwd=cwd
    )


def assert_one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_config_tree_is_found_and_has_the_groups():
    assert (config_dir() / "config.yaml").is_file()
    assert group_choices("sim") == ["grid", "pybullet"]
    assert {"greedy", "voronoi", "mtsp", "coscan"} <= set(group_choices("planner"))


def _uncommented_keys(path) -> list[str]:
    """Keys of a config file with neither a comment on their line nor a comment line right above."""
    lines = path.read_text().splitlines()
    bare = []
    for i, line in enumerate(lines):
        key = line.split("#", 1)[0]
        stripped = key.strip()
        if not stripped or stripped.startswith("-") or ":" not in stripped or line.lstrip().startswith("#"):
            continue
        name = stripped.split(":", 1)[0]
        if name == "defaults" or not name.replace("_", "").replace("-", "").isalnum():
            continue
        above = lines[i - 1].strip() if i > 0 else ""
        if "#" not in line and not above.startswith("#"):
            bare.append(f"{path.name}:{i + 1}: {name}")
    return bare


def test_every_config_key_carries_a_comment():
    # The project's rule: configs are the single home of parameters, each key with a short comment.
    bare = [entry for path in sorted(config_dir().rglob("*.yaml")) for entry in _uncommented_keys(path)]
    assert not bare, "config keys without a comment:\n" + "\n".join(bare)


def test_overrides_reach_the_composed_config():
    cfg = compose(["robots=9", "sim=grid", "seed=3", "planner=mtsp", "planner.obstacle_resistance=false"])
    assert cfg.robots == 9 and cfg.seed == 3
    assert cfg.sim.name == "grid" and cfg.planner.name == "mtsp"
    assert cfg.planner.obstacle_resistance is False


def test_bad_group_choice_names_the_valid_ones():
    with pytest.raises(NcmError, match=r"unknown sim 'foo'; valid choices: grid, pybullet"):
        compose(["sim=foo"])


def test_unknown_key_is_named():
    with pytest.raises(NcmError, match="unknown config key 'nosuchkey'"):
        compose(["nosuchkey=1"])


def test_cfg_prints_the_composed_config_in_any_working_directory(tmp_path):
    proc = ncm("eval", "--robots", "9", "sim=grid", "seed=3", "--cfg", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    docs = list(yaml.safe_load_all(proc.stdout))
    # Plain `ncm eval` runs eval.planners: the bundled model against CoScan.
    assert [d["planner"]["name"] for d in docs] == ["ncm", "coscan"]
    assert all(d["robots"] == 9 and d["seed"] == 3 and d["sim"]["name"] == "grid" for d in docs)


def test_planner_comma_list_composes_one_config_per_planner():
    proc = ncm("eval", "planner=greedy,coscan", "--cfg")
    assert proc.returncode == 0, proc.stderr
    docs = [d for d in yaml.safe_load_all(proc.stdout)]
    assert [d["planner"]["name"] for d in docs] == ["greedy", "coscan"]


@pytest.mark.parametrize(
    "args,needle",
    [
        (("eval", "sim=foo"), "valid choices: grid, pybullet"),
        (("eval", "nosuchkey=1"), "nosuchkey"),
        (("eval", "--robots", "0"), "robots=0 is not valid: expected an integer >= 1"),
        (("eval", "planner=nope"), "unknown planner 'nope'"),
        (("eval", "--bogus"), "--bogus"),
        (("eval", "episode.frontier_reachability=maybe"), "episode.frontier_reachability='maybe' is not valid"),
        (("eval", "planner=ncm", "planner.hold_goal_order=maybe"), "planner.hold_goal_order takes true or false, got 'maybe'"),
        (("eval", "log.mcap=flase"), "log.mcap takes true or false"),
        (("eval", "episode.max_steps_base=-5"), "episode.max_steps_base=-5 is not valid: expected a number >= 0"),
        (("eval", "episode.max_steps_base=0", "episode.max_steps_per_m2=0"), "step cap"),
        (("eval", "resume=/nonexistent/run"), "is not an ncm eval run"),
        (("bench", "plan", "planner.bench.repeats=abc"), "planner.bench.repeats='abc' is not valid"),
        (("bench", "learn", "train.bench.frontiers=1.5x"), "'1.5x'"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, needle):
    assert_one_line_error(ncm(*args), needle)


@pytest.mark.parametrize(
    "args,needle",
    [
        (("ablate", "sim=foo"), "unknown sim 'foo'"),
        (("ablate", "planner=coscan"), "evaluates planner=ncm"),
        (("ablate", "history=maybe"), "takes true or false"),
        (("ablate", "affinity=nope"), "planner.affinity='nope' is not valid"),
        (("ablate", "resume=/nonexistent/run"), "is not an ncm ablate run"),
        (("generalize", "robots=3"), "generalize.robots=[2,5,9]"),
        (("generalize", "generalize.robots=[0]"), "generalize.robots=[0] is not valid: expected a non-empty list of integers >= 1"),
        (("generalize", "planner=nope"), "unknown planner 'nope'"),
        (("generalize", "generalize.robots=5"), "generalize.robots=5 is not valid: expected a non-empty list"),
        (("generalize", "generalize.planners=ncm"), "generalize.planners='ncm' is not valid: expected a non-empty list"),
        (("ablate", "planner.history=false"), "name the variant as history="),
        (("ablate", "affinity=neural"), "is the full model itself"),
        (("ablate", "ablate.variants.correlation.checkpoint=/nonexistent.pt"), "/nonexistent.pt does not exist"),
        (("ablate", "planner.checkpoint=mine.pt"), "add ablate=bundled"),
        (("ablate", "ablate=nope"), "unknown ablate 'nope'"),
        (("eval", "planner=ncm", "planner.checkpoint=bundled:nope"), "no bundled model of that name"),
        (("eval", "resume=/nonexistent/run", "sim=grid"), "drop 'sim=grid'"),
        (("eval", "planner=greedy", "planner.label=a_b"), "planner label 'a_b'"),
        (("train", "sim=foo"), "unknown sim 'foo'"),
        (("average", "/nonexistent/a.pt", "/nonexistent/b.pt", "--out", "/nonexistent/c.pt"), "/nonexistent/a.pt does not exist"),
        (("average", "a.pt", "--out", "c.pt"), "at least two"),
    ],
)
def test_experiment_commands_reject_bad_input_in_one_line(args, needle):
    assert_one_line_error(ncm(*args), needle)


def test_a_team_too_large_for_the_scene_fails_before_any_episode_starts(tmp_path):
    out = tmp_path / "run"
    proc = ncm("eval", "robots=1000", "scene=procedural:small:0", "sim=grid", "--out", str(out))
    assert_one_line_error(proc, "cannot place 1000 robots")
    assert "episodes (0 already done)" not in proc.stdout  # the sweep never started
    assert not out.exists()


def test_replay_of_a_missing_log_is_one_line(tmp_path):
    assert_one_line_error(ncm("replay", str(tmp_path / "nope.mcap")))


def test_planner_keys_in_a_sweep_go_to_the_planners_that_have_them():
    proc = ncm("eval", "planner=ncm,coscan", "planner.checkpoint=/m.pt", "planner.tour=tsp", "--cfg")
    assert proc.returncode == 0, proc.stderr
    ncm_cfg, coscan_cfg = (d["planner"] for d in yaml.safe_load_all(proc.stdout))
    assert ncm_cfg["checkpoint"] == "/m.pt" and "tour" not in ncm_cfg
    assert coscan_cfg["tour"] == "tsp" and "checkpoint" not in coscan_cfg
    assert_one_line_error(ncm("eval", "planner=ncm,coscan", "planner.nokey=1"), "planner.nokey")
