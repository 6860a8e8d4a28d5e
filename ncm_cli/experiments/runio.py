"""Run directories: atomic writes, episode tables, and the saved overrides that make a run
resumable."""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime
from pathlib import Path
from typing import IO, Callable

import yaml

from ncm_cli.errors import NcmError

RUN_FILE = "run.yaml"  # the overrides a run was composed from; its presence marks a run dir
ENVIRONMENT_FILE = "environment.jsonl"  # one JSON line per start or resume: host, Python, package versions
COMMAND_LINE: list[str] = []  # ``ncm ...`` as typed, set by the CLI entry point (empty when called from Python)


def atomic_write(path: Path, write: Callable[[IO], None], binary: bool = False) -> None:
    """Call ``write(handle)`` on a temporary file in the same folder, then rename it over
    ``path``: readers never see half a file, and an interrupted write leaves the old one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        # mkstemp makes the file owner-only (0600); results get the mode any new file gets.
        os.fchmod(fd, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8", "newline": ""})) as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _read_umask() -> int:
    mask = os.umask(0)  # the only way to read it; set straight back, once, at import
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda handle: handle.write(text))


def append_text(path: Path, text: str) -> None:
    """``text`` (on lines of its own) after the file's present bytes, which stay as they are (even
    unreadable, or edited by hand), atomically."""
    path = Path(path)
    old = path.read_bytes() if path.is_file() else b""
    if old and not old.endswith(b"\n"):
        old += b"\n"
    new = text.encode("utf-8") + (b"" if text.endswith("\n") else b"\n")
    atomic_write(path, lambda handle: handle.write(old + new), binary=True)


def write_csv(path: Path, rows: list[dict], columns: list[str]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buffer.getvalue())


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def write_json(path: Path, payload) -> None:
    atomic_write_text(path, json.dumps(payload, indent=2) + "\n")


def default_run_dir(command: str) -> Path:
    return Path("runs") / command / datetime.now().strftime("%Y%m%d-%H%M%S")


def save_run_spec(run_dir: Path, command: str, overrides: list[str], extra: dict | None = None) -> None:
    spec = {"command": command, "overrides": list(overrides), **(extra or {})}
    atomic_write_text(Path(run_dir) / RUN_FILE, yaml.safe_dump(spec, sort_keys=False))


def load_run_spec(run_dir: str | Path, command: str) -> dict:
    run_dir = Path(run_dir)
    spec_path = run_dir / RUN_FILE
    if not spec_path.is_file():
        raise NcmError(f"resume: {run_dir} is not an ncm {command} run (no {RUN_FILE})")
    try:
        spec = yaml.safe_load(spec_path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise NcmError(f"resume: {spec_path} is corrupt ({exc.__class__.__name__})") from None
    if not isinstance(spec, dict) or spec.get("command") != command or not isinstance(spec.get("overrides"), list):
        raise NcmError(f"resume: {run_dir} is not an ncm {command} run")
    return spec


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop now: drop queued jobs and end the running ones (finished rows are already written).
    ``shutdown`` alone would wait for every running episode."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    # The pool's manager thread closes its wake-up pipe as it ends; Python 3.11's exit hook writes
    # to that pipe without its lock, and if the two overlap the exit prints a traceback (EBADF)
    # under the run's one-line error. Waiting for the thread closes that window; it is taken
    # before shutdown(), which drops the pool's reference to it.
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=10)
    if manager is not None:
        manager.join(timeout=10)
