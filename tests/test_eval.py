"""End to end: episodes, `ncm eval` outputs, resume and determinism."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from _procs import kill_a_worker, needs_proc, start_ncm, stderr_after_a_worker_died, terminate_once_started
from ncm_cli import stop
from ncm_cli.config import compose
from ncm_cli.episode import run_episode
from ncm_cli.experiments import host
from ncm_cli.experiments.evaluate import EPISODE_COLUMNS

REPO = Path(__file__).resolve().parents[1]
LAB_IPA = REPO.parent / "shared" / "scenes" / "ipa" / "lab_ipa.yaml"
REQUIRED = (
    "scene,area_m2,size_bin,planner,robots,seed,sim,steps,coverage,done_reason,plan_ms_mean,plan_ms_p95,"
    "path_length_m,collisions,wall_s"
).split(",")
CLOCK_COLUMNS = {"wall_s", "loop_s", "plan_ms_mean", "plan_ms_p95"}


def ncm(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ncm_cli.cli", *args], capture_output=True, text=True, timeout=900, cwd=cwd)


def rows_of(run_dir: Path) -> list[dict]:
    with open(run_dir / "episodes.csv", newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize("planner", ["greedy", "voronoi", "mtsp", "coscan"])
def test_every_planner_completes_lab_ipa_on_the_grid_sim(planner):
    cfg = compose(["sim=grid", f"planner={planner}", "robots=3"])
    result = run_episode(cfg, str(LAB_IPA), seed=0)
    assert result.done_reason == "complete", result
    assert result.coverage >= 0.95, result
    assert 0 < result.steps < 6000
    assert result.steps_to_90 <= result.steps_to_95 <= result.steps


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["greedy", "voronoi", "mtsp", "coscan"])
def test_every_planner_completes_lab_ipa_on_pybullet(planner):
    cfg = compose(["sim=pybullet", f"planner={planner}", "robots=3"])
    result = run_episode(cfg, str(LAB_IPA), seed=0)
    assert result.done_reason == "complete", result
    assert result.coverage >= 0.95, result


def test_same_config_and_seed_give_the_same_episode():
    cfg = compose(["sim=grid", "planner=coscan", "scene=procedural:small:1", "episode.max_steps_base=300"])
    first = run_episode(cfg, cfg.scene, seed=4)
    second = run_episode(cfg, cfg.scene, seed=4)
    strip = lambda r: {k: v for k, v in r.row().items() if k not in CLOCK_COLUMNS}  # noqa: E731
    assert strip(first) == strip(second)
    assert first.coverage_curve == second.coverage_curve
    other = run_episode(cfg, cfg.scene, seed=5)
    assert other.coverage_curve != first.coverage_curve


def test_eval_writes_the_tables_and_resumes_without_rerunning(tmp_path):
    out = tmp_path / "run"
    args = ("eval", "sim=grid", "planner=greedy,coscan", "scenes=procedural:small:0,1", "--episodes", "1", "--out", str(out))
    proc = ncm(*args)
    assert proc.returncode == 0, proc.stderr
    rows = rows_of(out)
    assert len(rows) == 4
    assert set(REQUIRED) <= set(rows[0]) and list(rows[0]) == EPISODE_COLUMNS
    for row in rows:
        assert 0.0 <= float(row["coverage"]) <= 1.0
        assert row["done_reason"] in {"complete", "max_steps", "stuck"}
        assert row["host"] == host.host_label() != ""
    summary = json.loads((out / "summary.json").read_text())
    assert {r["planner"] for r in summary["rows"]} == {"greedy", "coscan"}
    assert all(r["steps_change_pct_vs_best_other"] is not None for r in summary["rows"])
    overall = {r["planner"]: r for r in summary["overall"]}
    assert set(overall) == {"greedy", "coscan"}
    for planner, entry in overall.items():
        mine = [float(r["steps"]) for r in rows if r["planner"] == planner]
        assert entry["episodes"] == len(mine) and entry["steps"] == pytest.approx(sum(mine) / len(mine))
    assert "| size bin | planner |" in (out / "summary.md").read_text()
    [started] = [json.loads(line) for line in (out / "environment.jsonl").read_text().splitlines()]
    assert started["host"] == host.host_label() and started["command"].startswith("ncm eval sim=grid")
    assert {"ncm", "numpy", "torch", "scikit-fmm"} <= set(started["packages"])

    # Simulate an interruption: the last episode is lost; resume reruns only that one.
    kept = rows[:-1]
    with open(out / "episodes.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=EPISODE_COLUMNS)
        writer.writeheader()
        writer.writerows(kept)
    proc = ncm("eval", f"resume={out}")
    assert proc.returncode == 0, proc.stderr
    resumed = rows_of(out)
    assert len(resumed) == 4
    assert resumed[:3] == kept  # untouched, wall-clock included: not rerun
    environments = [json.loads(line) for line in (out / "environment.jsonl").read_text().splitlines()]
    assert environments[0] == started and environments[1]["command"] == f"ncm eval resume={out}"
    lost, redone = rows[-1], resumed[-1]
    assert {k: v for k, v in lost.items() if k not in CLOCK_COLUMNS} == {
        k: v for k, v in redone.items() if k not in CLOCK_COLUMNS
    }


def test_eval_bad_scene_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "run"
    proc = ncm("eval", "sim=grid", f"scene={tmp_path / 'missing.yaml'}", "--out", str(out))
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (out / "episodes.csv").exists()


def test_the_host_label_names_the_cpu_and_its_widest_vector_unit(monkeypatch):
    avx2 = "fpu sse2 avx avx2 fma"
    monkeypatch.setattr(host, "_cpuinfo", lambda: {"model name": "Example CPU", "flags": avx2})
    assert host.host_label() == "Example CPU (avx2)"
    monkeypatch.setattr(host, "_cpuinfo", lambda: {"model name": "Example CPU", "flags": f"{avx2} avx512f avx512bw"})
    assert host.vector_level() == "avx2"  # torch's AVX512 kernels need VL and DQ too
    monkeypatch.setattr(host, "_cpuinfo", lambda: {"flags": f"{avx2} avx512f avx512bw avx512vl avx512dq"})
    assert host.vector_level() == "avx512" and host.cpu_model() != ""
    monkeypatch.setattr(host, "_cpuinfo", lambda: {"flags": "fpu sse2"})
    assert host.vector_level() == "sse"


def test_bench_episode_json_has_the_figures():
    proc = ncm("bench", "episode", "--steps", "20", "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)  # stdout is exactly one JSON object
    for backend in ("grid", "pybullet"):
        assert result[backend]["robot_steps_per_s"] > 0 and result[backend]["steps"] == 20
    assert set(result["plan_ms"]) == {"greedy", "voronoi", "mtsp", "coscan"}
    assert all(ms > 0 for ms in result["plan_ms"].values())
    record = result["host"]  # figures are comparable only on like hosts
    assert record["cpu"] == host.cpu_model() and record["vector_level"] == host.vector_level()
    assert record["cpu_count"] >= 1 and record["torch"] == torch.__version__
    assert record["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability() != ""


def test_bench_profile_writes_stats_and_prints_the_top_functions(tmp_path, capsys):
    import pstats

    from ncm_cli.experiments.bench import profiled

    cfg = compose(["sim=grid", "planner=greedy", "log.mcap=false", "episode.max_steps_base=20", "episode.max_steps_per_m2=0"])
    result = profiled(lambda: run_episode(cfg, "procedural:small:0", 0), tmp_path / "bench.prof")
    assert result.steps == 20
    stats = pstats.Stats(str(tmp_path / "bench.prof"))
    assert any(name == "run_episode" for (_, _, name) in stats.stats)
    assert "cumulative" in capsys.readouterr().err


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGINT"])
def test_sigterm_and_ctrl_c_stop_eval_and_say_how_to_resume(tmp_path, signame):
    import signal

    out = tmp_path / "run"
    # 30 episodes: far longer than the delay below, so the signal always lands mid-run. With one
    # episode it could finish first on a fast machine, and then the test proved nothing.
    proc = start_ncm("eval", "sim=grid", "planner=greedy", "scene=procedural:mp3d-large:0", "--episodes", "30",
                     "log.mcap=false", "--out", str(out))
    stderr, _ = terminate_once_started(proc, out, settle_s=1.0, signum=getattr(signal, signame))
    assert proc.returncode == 130, stderr
    assert f"resume with `ncm eval resume={out}`" in stderr.replace("\n", "")
    assert "Traceback" not in stderr
    kept = (out / "episodes.csv").read_text().splitlines()[1:] if (out / "episodes.csv").is_file() else []
    assert len(kept) < 30  # it stopped early, and what finished was kept


def test_an_interrupt_that_a_c_extension_wrapped_still_stops_like_ctrl_c(tmp_path, monkeypatch, capsys):
    """A SIGTERM that lands in a C extension's callback into Python (numba's dispatcher
    unpickling a constant) comes back as that extension's SystemError, caused by the
    KeyboardInterrupt: the run must still stop with the resume line and exit 130, no traceback."""
    import signal

    import ncm_cli.episode
    from ncm_cli import cli

    real = ncm_cli.episode.run_episode
    calls = []

    def episode_then_interrupted(cfg, spec, seed, *args, **kwargs):
        calls.append(seed)
        if len(calls) == 1:
            return real(cfg, spec, seed, *args, **kwargs)
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("CPUDispatcher(<function _loop>) returned a result with an exception set") from exc

    monkeypatch.setattr(ncm_cli.episode, "run_episode", episode_then_interrupted)  # evaluate imports it per episode
    out = tmp_path / "run"
    handler = signal.getsignal(signal.SIGTERM)
    try:
        with pytest.raises(SystemExit) as exit_info:
            cli.main(["eval", "sim=grid", "planner=greedy", "scene=procedural:small:0", "--episodes", "3", "--jobs", "1",
                      "log.mcap=false", "episode.max_steps_base=30", "episode.max_steps_per_m2=0", "--out", str(out)])
    finally:
        signal.signal(signal.SIGTERM, handler)
    captured = capsys.readouterr()
    assert exit_info.value.code == 130
    err = captured.err.replace("\n", "")
    assert "1 episode(s) kept" in err and f"resume with `ncm eval resume={out}`" in err
    assert "Traceback" not in err  # exit 130 comes only from the interrupt handler of main()
    assert len((out / "episodes.csv").read_text().splitlines()) == 2  # the finished episode is on disk
    assert stop.is_interrupt(SystemError("x")) is False


def test_ncm_routes_ctrl_c_like_sigterm_and_gives_the_callers_handlers_back(monkeypatch):
    """Inside ``ncm`` Ctrl-C goes through the SIGTERM handler (deferred inside episodes), unless
    the caller ignores it; an in-process call, stopped or not, puts the caller's handlers back and
    leaves no stop request behind. (The SIGINT case of the test above passes with Python's own
    handler too: this one shows the routing.)"""
    import signal

    from ncm_cli import cli

    seen = {}

    def record(*args, **kwargs):
        seen["SIGINT"] = signal.getsignal(signal.SIGINT)
        seen["SIGTERM"] = signal.getsignal(signal.SIGTERM)
        stop.request()  # as a Ctrl-C that stopped the call would leave it

    monkeypatch.setattr(cli, "app", record)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    for sigint in (signal.default_int_handler, signal.SIG_IGN):
        signal.signal(signal.SIGINT, sigint)
        try:
            with pytest.raises(SystemExit):
                cli.main(["scenes"])
            expected = cli._terminate if sigint is signal.default_int_handler else signal.SIG_IGN
            assert seen["SIGINT"] is expected and seen["SIGTERM"] is cli._terminate
            assert signal.getsignal(signal.SIGINT) is sigint and signal.getsignal(signal.SIGTERM) is before[1]
            stop.raise_if_requested()  # cleared: a later call runs
        finally:
            signal.signal(signal.SIGINT, before[0])
            signal.signal(signal.SIGTERM, before[1])

    def interrupted(*args, **kwargs):
        stop.on_signal()  # what Ctrl-C does outside an episode: the request, and the interrupt now

    monkeypatch.setattr(cli, "app", interrupted)
    try:
        with pytest.raises(SystemExit) as exit_info:
            cli.main(["scenes"])
        assert exit_info.value.code == 130
        assert signal.getsignal(signal.SIGINT) is before[0] and signal.getsignal(signal.SIGTERM) is before[1]
        stop.raise_if_requested()
    finally:
        signal.signal(signal.SIGINT, before[0])
        signal.signal(signal.SIGTERM, before[1])


def test_a_stop_request_that_was_swallowed_still_ends_the_episode():
    """SIGTERM raises KeyboardInterrupt wherever the main thread is; where code swallows it, the
    flag it also sets stops the episode at its next step instead of letting the run go on."""
    cfg = compose(["sim=grid", "planner=greedy", "log.mcap=false"])
    stop.request()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_episode(cfg, "procedural:small:0", 0)
    finally:
        stop.clear()
    assert run_episode(cfg, "procedural:small:0", 0).steps > 0  # cleared: episodes run again


def test_inside_an_episode_a_stop_request_waits_for_the_next_step():
    """The SIGTERM handler raises at once outside episodes; inside one it only sets the flag
    (the loop raises at its next step), unless a request is already pending."""
    try:
        with pytest.raises(KeyboardInterrupt):
            stop.on_signal()
        stop.clear()
        with stop.deferred():
            stop.on_signal()  # deferred: no interrupt here
            with pytest.raises(KeyboardInterrupt):
                stop.raise_if_requested()
            with pytest.raises(KeyboardInterrupt):
                stop.on_signal()  # a second signal while the first is pending
    finally:
        stop.clear()
    cfg = compose(["sim=grid", "planner=greedy", "log.mcap=false"])

    class SignalAtStep3:
        signalled_at = last_step = None

        def on_step(self, step, *args, **kwargs):
            self.last_step = step
            if step == 3:
                stop.on_signal()  # what the handler does when SIGTERM arrives mid-episode
                self.signalled_at = step  # reached only because the episode defers the interrupt

    observer = SignalAtStep3()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_episode(cfg, "procedural:small:0", 0, observer=observer)
    finally:
        stop.clear()
    assert observer.signalled_at == 3 and observer.last_step == 3  # stopped before step 4 ran


@needs_proc
def test_a_killed_worker_is_one_line_and_keeps_the_run_resumable(tmp_path):
    out = tmp_path / "run"
    proc = start_ncm("eval", "sim=grid", "planner=greedy", "scenes=procedural:mp3d-large:0,1", "log.mcap=false",
                     "--jobs", "2", "--out", str(out))
    kill_a_worker(proc)
    assert f"resume with `ncm eval resume={out}`" in stderr_after_a_worker_died(proc)
    assert (out / "run.yaml").is_file()


def test_coverage_count_is_the_open_cells_of_the_ground_truth():
    import numpy as np

    from ncm_cli.types import GridGeometry, OccupancyMap

    rng = np.random.default_rng(3)
    geometry = GridGeometry(shape=(37, 53), resolution=0.1, origin=(0.0, 0.0))
    explored, occupied, truth = (rng.random(geometry.shape) < p for p in (0.6, 0.2, 0.7))
    occ = OccupancyMap(geometry, explored, occupied)
    want = int((explored & ~occupied & truth).sum())
    scratch = np.ones(geometry.shape, dtype=bool)  # stale contents must not leak into the count
    assert occ.open_cells(within=truth) == want == occ.open_cells(within=truth, out=scratch)
    assert not occ.occupied[~occupied].any() and occ.explored.sum() == explored.sum()  # inputs untouched
