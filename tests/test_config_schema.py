"""The config schema (ncm_cli/config_schema.py): every key of conf/ carries a bracketed type
annotation, and a bad value of any key is one line with exit code 2, never a traceback.

The sweep tries every numeric key of the configs `ncm eval` and `ncm train` compose with -1, 0
and a word: the schema refuses it in one line naming the key, or takes it, and then a run that
reads the key must end normally. The default suite checks every refusal and runs a sample of
the values taken; `-m slow` runs them all."""

from __future__ import annotations

import copy
import io
import random
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from ncm_cli import config_schema
from ncm_cli.config import _compose_with_choices, compose, config_dir
from ncm_cli.errors import NcmError
from ncm_cli.train.trainer import train_overrides

REPO = Path(__file__).resolve().parents[1]
VALUES = (-1, 0, "abc")  # as Hydra reads `key=-1`, `key=0`, `key=abc`
SHORT = ["scene=procedural:small:0", "episode.max_steps_base=40", "episode.max_steps_per_m2=0", "log.mcap=false"]
TINY_TRAIN = ["train.scenes=procedural:small:0-1", "train.updates=1", "train.episodes_per_update=1", "train.workers=1",
              "train.save_every=1", "train.minibatches=2", "train.epochs=1"]
COMMANDS = {"eval": [], "train": train_overrides([])}  # the overrides each command composes with
SAMPLE = 8  # values the schema takes that the default suite runs (-m slow: all of them)


# ------------------------------------------------------------------ the annotations


def test_every_key_of_every_config_file_carries_an_annotation_that_parses():
    problems = []
    for name, parsed in config_schema.conf_files().items():
        problems += [f"{m}: no [type] annotation at the start of its comment" for m in parsed.missing]
        problems += parsed.errors
    assert not problems, "conf/ keys whose annotation is missing or wrong:\n" + "\n".join(problems)


def test_every_default_value_is_one_its_annotation_allows():
    # A default outside its own range would make every command refuse to start.
    for overrides in COMMANDS.values():
        compose(overrides)
    for group in sorted(p.name for p in config_dir().iterdir() if p.is_dir()):
        for option in sorted(p.stem for p in (config_dir() / group).glob("*.yaml") if not p.stem.startswith("_")):
            compose([f"{group}={option}"])


def test_a_key_has_one_annotation_in_every_file_of_its_group():
    # planner.threads is the same key under planner=ncm and planner=ans_cen: one type, so that
    # a key read by shared code (or a stored run's override) means one thing.
    seen: dict[str, tuple[str, str]] = {}
    clashes = []
    for name, parsed in config_schema.conf_files().items():
        group = name.split("/", 1)[0] if "/" in name else ""
        for path, leaf in _leaves(parsed.tree):
            key = f"{group}.{path}" if group else path
            if key in seen and seen[key][0] != leaf.text:
                clashes.append(f"{key}: [{seen[key][0]}] in {seen[key][1]}, [{leaf.text}] in {leaf.where}")
            seen.setdefault(key, (leaf.text, leaf.where))
    assert not clashes, "\n".join(clashes)


def _leaves(branch, prefix=""):
    for key, node in branch.children.items():
        if isinstance(node, config_schema.Branch):
            yield from _leaves(node, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", node


@pytest.mark.parametrize("text, allowed, refused", [
    ("float > 0", [0.1, 3], [0, -1, "abc", True, float("inf")]),
    ("int >= 0 | null", [0, 7, None], [-1, 1.5, "3", False]),
    ("0 <= float <= 1", [0, 0.5, 1], [-0.1, 1.01]),
    ("nearest | tsp", ["tsp"], ["TSP", 1]),
    ("list[0 <= int <= 255, len 4]", [[0, 0, 0, 255]], [[0, 0, 0], [0, 0, 0, 256]]),
    ("list[str, len >= 1]", [["ncm"]], [[], "ncm"]),
    ("dict[{family: gibson | mp3d, min_m2: float >= 0}]", [{"x": {"family": "mp3d", "min_m2": 1}}],
     [{"x": {"family": "mp3d"}}, {"x": {"family": "mp3d", "min_m2": 1, "other": 2}}]),
])
def test_the_annotation_grammar(text, allowed, refused):
    from pydantic import TypeAdapter, ValidationError

    adapter = TypeAdapter(config_schema.parse_annotation(text).pytype())
    for value in allowed:
        adapter.validate_python(value)
    for value in refused:
        with pytest.raises(ValidationError):
            adapter.validate_python(value)


# ------------------------------------------------------------------ the sweep


def _numeric_keys(data: dict, prefix: str = "") -> list[str]:
    out = []
    for key, value in data.items():
        if isinstance(value, dict):
            out += _numeric_keys(value, f"{prefix}{key}.")
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out.append(f"{prefix}{key}")
    return out


def _with(data: dict, key: str, value) -> dict:
    out = copy.deepcopy(data)
    node = out
    *parents, last = key.split(".")
    for part in parents:
        node = node[part]
    node[last] = value
    return out


def _sweep() -> tuple[list[tuple[str, str, object, str]], list[tuple[str, str, object]]]:
    """(refusals: command, key, value, message), (values the schema takes: command, key, value)."""
    refused, taken = [], []
    for command, overrides in COMMANDS.items():
        cfg, choices = _compose_with_choices(overrides, "config")
        data = OmegaConf.to_container(cfg, resolve=True)
        for key in _numeric_keys(data):
            for value in VALUES:
                try:
                    config_schema.check(_with(data, key, value), choices)  # what compose() calls
                except NcmError as exc:
                    refused.append((command, key, value, str(exc)))
                else:
                    taken.append((command, key, value))
    return refused, taken


SWEEP = _sweep()


def test_every_numeric_key_refuses_minus_one_zero_and_a_word_in_one_line_or_takes_them():
    refused, taken = SWEEP
    assert len(refused) + len(taken) > 3 * 300  # both configs, every numeric key
    bad = [(c, k, v, m) for c, k, v, m in refused if "\n" in m or f"{k}=" not in m or "is not valid: expected" not in m]
    assert not bad, bad
    words = {(c, k) for c, k, v in taken if v == "abc"}
    assert not words, f"numeric keys that take a word: {sorted(words)}"
    unread = {(c, k, v) for c, k, v in taken if _runner(k) == "unread"}
    assert not unread, f"values taken by keys no run of the sweep reads (give _runner a run for them): {sorted(unread)}"


def test_the_sweep_sees_the_values_the_issue_reported():
    refused = {(k, v): m for c, k, v, m in SWEEP[0] if c == "eval"}
    assert refused[("mapping.cell_m", 0)] == "mapping.cell_m=0 is not valid: expected a number > 0"
    assert refused[("seed", -1)] == "seed=-1 is not valid: expected an integer >= 0"
    for key, value in [("mapping.max_evidence", 0), ("procedural.aspect_max", 0), ("robot.camera.hfov_deg", "abc")]:
        assert (key, value) in refused


def test_hydra_reads_the_values_as_the_sweep_sets_them():
    # The sweep sets -1 / 0 / 'abc' in the composed config; on the command line Hydra parses them
    # (`mapping.cell_m=0` is the integer 0). The outcome is the same through compose().
    refused = {(c, k, v): m for c, k, v, m in SWEEP[0]}
    for command, key, value in [("eval", "mapping.cell_m", 0), ("eval", "robot.camera.hfov_deg", "abc"),
                                ("eval", "planner.plan_every", 0), ("train", "planner.hidden", -1),
                                ("train", "train.gamma", 0)]:
        overrides = COMMANDS[command] + [f"{key}={value}"]
        if (command, key, value) in refused:
            with pytest.raises(NcmError) as info:
                compose(overrides)
            assert str(info.value) == refused[(command, key, value)]
        else:
            assert OmegaConf.select(compose(overrides), key) == value


def _runs() -> list[tuple[str, str, object]]:
    taken = sorted({(c, k, v) for c, k, v in SWEEP[1]}, key=str)
    return taken


def _sample() -> list[tuple[str, str, object]]:
    # Values an episode reads (not train.*, not the bench / mesh / ROS map keys), a fixed sample.
    episode = [r for r in _runs() if _runner(r[1]) == "episode"]
    return random.Random(42).sample(episode, min(SAMPLE, len(episode)))


UNREAD = ("bench.", "bench_team.", "gym.", "log.render.", "ablate.", "generalize.", "executor.")


def _runner(key: str) -> str:
    """What reads ``key``: the run a value the schema takes must end normally in."""
    if key.startswith(UNREAD):
        return "unread"  # read by a command the sweep does not run (ncm bench, replay, ablate, the gym env)
    if key in ("robots", "seed", "episodes", "jobs") or key.startswith("plots."):
        return "eval_command"  # read by the command itself: its sweep, its figures
    if key.startswith("train.bench."):
        return "bench_learn"
    if key.startswith("planner.bench."):
        return "bench_plan"
    if key.startswith("train."):
        return "train"
    if key.startswith("log."):
        return "logged_episode"
    if key.startswith("scene_loading.mesh_"):
        return "mesh"
    if key.startswith("scene_loading.ros_"):
        return "rosmap"
    if key.startswith("procedural.bins."):
        return "procedural_bin"
    return "episode"


def run_with(command: str, key: str, value, tmp_path: Path) -> str:
    """Compose as the command does, with ``key=value``, and run what reads the key: an NcmError
    (bad input found by a check across keys) is a normal end too, as long as it is one line.
    Returns "ran" or the one line."""
    from ncm_cli.episode import run_episode
    from ncm_cli.scene import load_scene

    kind = _runner(key)
    if kind == "eval_command":
        code, err = _ncm_in_process(["eval", "planner=coscan", *SHORT, f"out={tmp_path / 'run'}", f"{key}={value}"])
        assert code in (0, 2) and (code == 0 or err.count("\n") == 1), (code, err)
        return "ran" if code == 0 else err.strip()
    extra = TINY_TRAIN if kind == "train" else []
    try:
        cfg = compose(COMMANDS[command] + SHORT + extra + [f"{key}={value}"])
        if kind == "episode":
            run_episode(cfg, cfg.scene, seed=cfg.seed)
        elif kind == "logged_episode":
            from ncm_cli.logs import run_logged_episode

            run_logged_episode(cfg, cfg.scene, 0, tmp_path / "episode.mcap")
        elif kind == "train":
            from ncm_cli.train import train_cli

            train_cli(OmegaConf.merge(cfg, {"out": str(tmp_path / "train")}))
        elif kind == "bench_learn":
            from ncm_cli.train.bench import bench_learn_cli

            with redirect_stdout(io.StringIO()):
                bench_learn_cli(compose(["planner=ncm", "train.bench.repeats=1", f"{key}={value}"]), True)
        elif kind == "bench_plan":
            from ncm_cli.ncm.bench import bench_plan_cli

            with redirect_stdout(io.StringIO()):
                bench_plan_cli(compose(["planner=ncm", "planner.bench.repeats=1", "planner.bench.large_map.repeats=1",
                                        f"{key}={value}"]), True)
        elif kind == "mesh":
            from ncm_cli.scene import extrude_to_mesh

            obj = extrude_to_mesh(load_scene("procedural:small:0", cfg), tmp_path / "plan.obj")
            load_scene(str(obj), OmegaConf.merge(cfg, {"scene_loading": {"mesh_cache_dir": str(tmp_path / "cache")}}))
        elif kind == "rosmap":
            from PIL import Image

            Image.new("L", (60, 40), 254).save(tmp_path / "room.pgm")
            (tmp_path / "room.yaml").write_text("image: room.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n")
            load_scene(str(tmp_path / "room.yaml"), cfg)
        elif kind == "procedural_bin":
            load_scene(f"procedural:{key.split('.')[2]}:0", cfg)
    except NcmError as exc:
        assert "\n" not in str(exc), str(exc)
        return str(exc)
    return "ran"


@pytest.mark.parametrize("command, key, value", _sample())
def test_a_sample_of_the_values_the_schema_takes_runs_an_episode(command, key, value, tmp_path):
    run_with(command, key, value, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("command, key, value", _runs())
def test_every_value_the_schema_takes_runs(command, key, value, tmp_path):
    run_with(command, key, value, tmp_path)


# ------------------------------------------------------------------ the issue's cases, in process and on the command line


@pytest.mark.parametrize("overrides, needle", [
    (["mapping.cell_m=0"], "mapping.cell_m=0 is not valid"),
    (["seed=-1", "sim=grid", "scene=procedural:small:0"], "seed=-1 is not valid"),
    (["mapping.max_evidence=0"], "mapping.max_evidence=0"),
    (["procedural.aspect_max=0"], "procedural.aspect_max=0"),
    (["robot.camera.hfov_deg=abc"], "robot.camera.hfov_deg='abc'"),
])
def test_the_reported_values_are_one_line_before_any_run(overrides, needle, tmp_path):
    out = tmp_path / "run"
    code, err = _ncm_in_process(["eval", "planner=coscan", *SHORT, f"out={out}", *overrides])
    assert code == 2, err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err, err
    assert not out.exists()


def _ncm_in_process(argv: list[str]) -> tuple[int, str]:
    from ncm_cli.cli import main

    err = io.StringIO()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        try:
            main(argv)
        except SystemExit as exc:
            return int(exc.code or 0), err.getvalue()
    return 0, err.getvalue()


def ncm(*args: str, cwd: Path | None = None, pythonpath: Path | None = None) -> subprocess.CompletedProcess:
    import os

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(str(p) for p in (pythonpath, REPO) if p))
    return subprocess.run([sys.executable, "-m", "ncm_cli.cli", *args], capture_output=True, text=True,
                          timeout=300, cwd=cwd, env=env)


@pytest.mark.parametrize("args, needle", [
    (("eval", "mapping.cell_m=0"), "mapping.cell_m=0 is not valid: expected a number > 0"),
    (("eval", "seed=-1", "sim=grid", "scene=procedural:small:0"), "seed=-1 is not valid: expected an integer >= 0"),
    (("eval", "mapping.cel_m=0.1"), "nearest valid keys: mapping.cell_m"),
    (("train", "train.gamma=abc"), "train.gamma='abc' is not valid: expected a number >= 0 and <= 1"),
])
def test_the_command_line_refuses_in_one_line_with_exit_2(args, needle, tmp_path):
    proc = ncm(*args, "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "run").exists()


def test_a_custom_planner_still_takes_keys_of_its_own(tmp_path):
    (tmp_path / "my_planners.py").write_text("from ncm_cli.planners.greedy import GreedyPlanner as Mine\n")
    proc = ncm("eval", "planner=custom,coscan", "planner.target=my_planners:Mine", "+planner.my_key=3", "--cfg",
               cwd=tmp_path, pythonpath=tmp_path)
    assert proc.returncode == 0, proc.stderr
    custom, coscan = (d["planner"] for d in yaml.safe_load_all(proc.stdout))
    assert custom["my_key"] == 3 and "my_key" not in coscan  # a built-in planner does not take it
    with pytest.raises(NcmError, match="unknown config key 'planner.my_key'.*needs planner=custom"):
        compose(["planner=coscan", "+planner.my_key=3"])


def test_a_resumed_training_run_checks_the_values_given_not_the_stored_config():
    from omegaconf import open_dict

    from ncm_cli.train.trainer import apply_resume_overrides

    stored = compose(train_overrides(["train.updates=1"]))
    with open_dict(stored):
        del stored.episode["stall_gain_pt"]  # a run from before the key existed
        stored.mapping.cell_m = 0.0  # and a value today's conf/ would refuse: the run keeps it
    out = apply_resume_overrides(stored, ["train.updates=3"])
    assert out.train.updates == 3 and out.mapping.cell_m == 0.0 and "stall_gain_pt" not in out.episode
    with pytest.raises(NcmError, match=r"^train.updates=-3 is not valid: expected an integer >= 0$"):
        apply_resume_overrides(stored, ["train.updates=-3"])
    with pytest.raises(NcmError, match="episode.stall_gain_pt=0 is not valid"):
        apply_resume_overrides(stored, ["episode.stall_gain_pt=0"])
