"""executor=process|ray: the same episodes whichever runs them, and Ray's failures as one line."""

from __future__ import annotations

import csv
import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _procs import needs_proc, start_ncm, terminate_once_started
from ncm_cli.errors import NcmError
from ncm_cli.experiments import executors

HAVE_RAY = importlib.util.find_spec("ray") is not None
needs_ray = pytest.mark.skipif(not HAVE_RAY, reason='ray is not installed (pip install -e ".[ray]")')
CLOCK_COLUMNS = {"wall_s", "loop_s", "plan_ms_mean", "plan_ms_p95", "host"}
SHORT = ["sim=grid", "scenes=procedural:small:0,1", "episode.max_steps_base=80", "episode.max_steps_per_m2=0",
         "log.mcap=false"]
# A small scene done in seconds beside a large one that runs far longer than the tests wait.
ONE_SHORT_ONE_LONG = ["sim=grid", "planner=greedy", "scenes=procedural:small,mp3d-large:0"]


def _sleep(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


def test_stopping_a_pool_waits_for_its_manager_thread():
    """Python 3.11's exit hook writes to the manager thread's wake-up pipe while that thread may be
    closing it (an EBADF traceback under a one-line error, seen in the SIGTERM tests); stop_pool
    must wait for the thread, which shutdown() no longer references once called."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from ncm_cli.experiments.runio import stop_pool

    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
    pool.submit(_sleep, 60)  # a job that would outlive the test
    manager = pool._executor_manager_thread
    joined = []
    original_join = manager.join
    manager.join = lambda timeout=None: (joined.append(timeout), original_join(timeout))[1]
    stop_pool(pool)
    assert joined and not manager.is_alive()


@pytest.fixture(scope="module")
def ray_cluster():
    """A local Ray for this file's tests, started once (a start costs seconds): the address that
    ``executor.address`` connects a sweep to."""
    import logging

    import ray

    handler = signal.getsignal(signal.SIGTERM)
    ray.init(address="local", num_cpus=2, include_dashboard=False, object_store_memory=100 * 1024 * 1024,
             log_to_driver=False, logging_level=logging.WARNING)
    signal.signal(signal.SIGTERM, handler)
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


def ncm_in_process(*args: str) -> None:
    """``ncm <args>`` in this process (no interpreter start); SIGTERM's handler is put back after."""
    from ncm_cli.cli import main

    handler = signal.getsignal(signal.SIGTERM)
    try:
        with pytest.raises(SystemExit) as exit_:
            main(list(args))
        assert exit_.value.code == 0
    finally:
        signal.signal(signal.SIGTERM, handler)


def rows_by_job(run_dir: Path) -> dict:
    with open(run_dir / "episodes.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {(r["scene_spec"], r["planner"], r["seed"]): {k: v for k, v in r.items() if k not in CLOCK_COLUMNS}
            for r in rows}


@needs_ray
def test_a_sweep_gives_the_same_rows_and_curves_under_processes_and_ray(tmp_path, ray_cluster):
    import numpy as np
    import ray as ray_module

    ncm_in_process("eval", *SHORT, "planner=greedy,coscan", "--jobs", "2", "--out", str(tmp_path / "process"))
    # This process is connected to ray_cluster already: the sweep runs there and leaves it up.
    ncm_in_process("eval", *SHORT, "planner=greedy,coscan", "executor=ray", "--out", str(tmp_path / "ray"))
    assert ray_module.is_initialized()
    process, ray = rows_by_job(tmp_path / "process"), rows_by_job(tmp_path / "ray")
    assert len(process) == 4 and process == ray
    curves = sorted(p.name for p in (tmp_path / "process" / "curves").iterdir())
    assert curves == sorted(p.name for p in (tmp_path / "ray" / "curves").iterdir()) and len(curves) == 4
    for name in curves:
        assert np.array_equal(np.load(tmp_path / "process" / "curves" / name), np.load(tmp_path / "ray" / "curves" / name))


def test_executor_ray_without_ray_installed_is_one_line_naming_the_install(tmp_path):
    out = tmp_path / "run"
    code = ("import sys; sys.modules['ray'] = None; from ncm_cli.cli import main; "
            f"main(['eval', 'sim=grid', 'planner=greedy', 'scene=procedural:small:0', 'executor=ray', '--out', {str(out)!r}])")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert executors.RAY_INSTALL in proc.stderr
    assert not out.exists()  # failed before the run directory was made


def test_bad_ray_settings_are_one_line_before_anything_starts():
    settings = {"name": "ray", "address": None, "cpus_per_task": 1, "max_retries": 0, "object_store_mb": 10,
                "log_to_driver": False, "usage_stats": False, "poll_s": 0.5}
    if HAVE_RAY:
        with pytest.raises(NcmError, match="object_store_mb"):
            executors.check_settings(settings)
    with pytest.raises(NcmError, match="not one of process, ray"):
        executors.check_settings({"name": "slurm"})
    with pytest.raises(NcmError, match="keeps the executor it began with"):
        executors.check_settings("ray")  # what `ncm train resume=<run> executor=ray` leaves in the config


@needs_ray
def test_ray_failures_map_to_a_lost_worker_bad_input_or_the_bug_itself():
    import ray

    crashed = executors.ray_failure(ray.exceptions.WorkerCrashedError(), ray)
    assert isinstance(crashed, executors.WorkerLost) and crashed.what.startswith("WorkerCrashedError: The worker died")
    node = executors.ray_failure(ray.exceptions.NodeDiedError("node 10.0.0.7 died"), ray)
    assert isinstance(node, executors.WorkerLost) and "NodeDiedError: node 10.0.0.7 died" == node.what
    wrapped = ray.exceptions.RayTaskError("ncm_job", "Traceback ...", ray.exceptions.OutOfMemoryError("task killed\nmore"))
    assert executors.ray_failure(wrapped, ray).what == "OutOfMemoryError: task killed"
    missing = NcmError("map file not found: /data/map.yaml")
    bad_input = ray.exceptions.RayTaskError("ncm_job", "Traceback ...", missing)
    assert executors.ray_failure(bad_input, ray) is missing  # met here on this machine: as it is
    missing.node = "worker-7"
    unwrapped = executors.ray_failure(bad_input, ray)
    assert type(unwrapped) is NcmError and str(unwrapped) == "map file not found: /data/map.yaml (on the Ray node worker-7)"
    bug = ray.exceptions.RayTaskError("ncm_job", "Traceback ...", ZeroDivisionError("division by zero"))
    assert executors.ray_failure(bug, ray) is bug  # keeps the worker's traceback
    from concurrent.futures.process import BrokenProcessPool

    assert isinstance(crashed, BrokenProcessPool)  # handled wherever a dead pool process is


def _descends_from(pid: int, root: int) -> bool:
    while pid > 1:
        if pid == root:
            return True
        try:
            pid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            return False
    return False


def running_ray_jobs(root: int) -> list[int]:
    """The workers of the Ray that process ``root`` started that are running a job now (an idle
    worker retitles itself ``ray::IDLE``); other programs' Rays on this machine are left alone."""
    pids = []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            title = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if title.startswith(b"ray::ncm_job") and _descends_from(int(entry.name), root):
            pids.append(int(entry.name))
    return pids


@needs_ray
@needs_proc
def test_a_lost_ray_worker_is_one_line_and_keeps_what_finished(tmp_path, ray_cluster):
    out = tmp_path / "run"
    proc = start_ncm("eval", *ONE_SHORT_ONE_LONG, "log.mcap=true", "executor=ray", f"executor.address={ray_cluster}",
                     "--out", str(out))
    deadline = time.time() + 90
    while not (out / "episodes.csv").is_file() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    running = running_ray_jobs(os.getpid())  # ray_cluster's workers
    assert running, proc.communicate(timeout=60)[1]  # the large scene's episode is still going
    os.kill(running[0], signal.SIGKILL)  # as the out-of-memory killer would
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr and "Ray worker was lost (WorkerCrashedError" in stderr
    assert f"resume with `ncm eval resume={out}`" in stderr.replace("\n", "")
    [kept] = rows_by_job(out).values()
    assert kept["scene_spec"] == "procedural:small:0"
    # The finished episode's log came back from its worker; the lost one left none.
    [log] = (out / "episodes").iterdir()
    assert log.name == "procedural-small-0_greedy_s0.mcap" and log.read_bytes().startswith(b"\x89MCAP")


@needs_ray
def test_sigterm_stops_a_ray_sweep_like_ctrl_c_and_says_how_to_resume(tmp_path):
    out = tmp_path / "run"
    # Its own private local Ray: ray.init's SIGTERM handler must not replace ncm's.
    proc = start_ncm("eval", *ONE_SHORT_ONE_LONG, "log.mcap=false", "executor=ray", "--jobs", "2", "--out", str(out))
    # Waits for the exit under a hang guard far above a normal stop, not a timing bound.
    stderr, _ = terminate_once_started(proc, out, settle_s=1.0)
    assert proc.returncode == 130, stderr
    # It did not wait for the large episode: no row of it, whatever the short one managed.
    kept = rows_by_job(out) if (out / "episodes.csv").is_file() else {}
    assert all(spec == "procedural:small:0" for spec, _, _ in kept), kept
    assert f"resume with `ncm eval resume={out}`" in stderr.replace("\n", "") and "Traceback" not in stderr


TINY_TRAINING = ["scene=procedural:small:0", "train.scenes=procedural:small:0-1", "train.updates=1",
                 "train.episodes_per_update=2", "train.save_every=1", "train.minibatches=2",
                 "train.epochs=1", "train.device=cpu", "episode.max_steps_base=24", "episode.max_steps_per_m2=0"]
TRAINING_CLOCKS = {"rollout_s", "update_s", "steps_per_s", "wall_s"}


@needs_ray
def test_a_training_run_gets_the_same_rollouts_and_update_under_processes_and_ray(tmp_path, ray_cluster):
    import torch

    from ncm_cli.config import compose
    from ncm_cli.experiments import runio
    from ncm_cli.ncm.io import MODEL_FILE
    from ncm_cli.train.trainer import train_cli, train_overrides

    # The rollouts in this process (spawning a pool costs more than this test's episodes), then
    # two at a time on Ray: neither the executor nor the number of workers may change them.
    for name, workers in (("process", 1), ("ray", 2)):
        train_cli(compose(train_overrides(TINY_TRAINING + [f"executor={name}", f"train.workers={workers}",
                                                           f"out={tmp_path / name}"])))
    process, ray = (runio.read_csv(tmp_path / name / "metrics.csv") for name in ("process", "ray"))
    strip = lambda rows: [{k: v for k, v in r.items() if k not in TRAINING_CLOCKS} for r in rows]  # noqa: E731
    assert len(process) == 1 and strip(process) == strip(ray)
    assert int(process[0]["decisions"]) > 0  # the rollouts had something to learn from
    weights = [torch.load(tmp_path / name / MODEL_FILE, map_location="cpu", weights_only=False)["actor"]
               for name in ("process", "ray")]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])  # the same PPO update from them
