"""Finding a command's pool worker processes, for the tests that kill one."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs /proc to find the pool workers")


def worker_pids(parent: int) -> list[int]:
    """The spawned pool workers among ``parent``'s children (not its resource tracker)."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (stat.parent / "cmdline").read_bytes()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == parent and b"spawn_main" in cmdline:
            pids.append(int(stat.parent.name))
    return pids


def kill_a_worker(proc, wait_s: float = 120.0, settle_s: float = 2.0) -> None:
    """SIGKILL one pool worker of the running command ``proc`` (a Popen), as the out-of-memory
    killer would, once its workers have started and had ``settle_s`` to begin work."""
    import os
    import signal
    import time

    deadline = time.time() + wait_s
    workers: list[int] = []
    while len(workers) < 2 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
        workers = worker_pids(proc.pid)
    assert workers, "the pool workers never started"
    time.sleep(settle_s)
    os.kill(workers[0], signal.SIGKILL)


def terminate_once_started(proc: subprocess.Popen, run_dir: Path, settle_s: float, signum=None) -> tuple[str, float]:
    """Send ``signum`` (default SIGTERM) to ``proc`` once it has written ``run_dir``/run.yaml and
    had ``settle_s`` to work; wait for it. Returns its stderr and the time the signal was sent."""
    import signal
    import time

    deadline = time.time() + 60
    while not (run_dir / "run.yaml").is_file() and time.time() < deadline:  # the run has started
        time.sleep(0.1)
    time.sleep(settle_s)
    proc.send_signal(signal.SIGTERM if signum is None else signum)
    sent = time.time()
    _, stderr = proc.communicate(timeout=60)
    return stderr, sent


def _default_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_ncm(*args: str) -> subprocess.Popen:
    """``ncm <args>`` in a child process, stdout and stderr captured. The child gets Ctrl-C's
    default disposition even where the test runs as a shell's background job (which ignores it)."""
    return subprocess.Popen([sys.executable, "-m", "ncm_cli.cli", *args], preexec_fn=_default_sigint,
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def stderr_after_a_worker_died(proc: subprocess.Popen) -> str:
    """Wait for ``proc`` after ``kill_a_worker``: it must end with one clear line and exit 1.
    Returns its stderr with the console's line wrapping undone."""
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr and "worker process died" in stderr, stderr
    return stderr.replace("\n", "")
