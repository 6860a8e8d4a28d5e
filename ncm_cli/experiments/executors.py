"""Where the jobs of a sweep (episodes) or of a training update (rollouts) run: ``executor=process``
(worker processes on this machine) or ``executor=ray`` (Ray tasks, on a local instance or a
cluster), behind one small interface.

``open_executor(cfg.executor, workers, initializer)`` gives an executor with

- ``imap_unordered(fn, jobs, on_start)``: runs ``fn(*args)`` for every ``args`` of ``jobs`` and
  yields ``(index, result)`` as each one ends (``on_start(index)``: called as a job starts, where
  the executor can tell);
- ``close(now)``: ends it; ``now`` (an interrupt, a failure): stop the running jobs instead of
  waiting for them;
- ``local_files``: whether what a job writes lands on this machine's disk (a Ray node may be
  another machine: there a job returns its files instead).

``fn`` and ``initializer`` must be module-level functions (they travel by name). A job runs the
same code on the same arguments whichever executor runs it, so its result is the same.

A worker lost mid-job (killed, out of memory, its node gone) raises ``BrokenProcessPool`` from a
process pool and ``WorkerLost`` (a subclass) from Ray: the callers already turn the first into
one line and the resume command, and so handle both.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import pickle
import signal
import socket
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Iterator, Sequence

from ncm_cli import stop
from ncm_cli.errors import NcmError, first_line

RAY_INSTALL = 'pip install -e ".[ray]"'
EXECUTORS = ("process", "ray")
MIB = 1024 * 1024


class WorkerLost(BrokenProcessPool):
    """A Ray worker or node was lost mid-job. ``what``: Ray's error, on one line."""

    def __init__(self, what: str):
        super().__init__(what)
        self.what = what


def import_ray():
    try:
        import ray
    except ImportError:
        raise NcmError(f"executor=ray needs Ray, an optional extra: {RAY_INSTALL} (or pip install \"ray>=2.9\")") from None
    return ray


def check_settings(settings) -> None:
    """Bad executor settings as one line, before any worker starts or any file is written."""
    if not hasattr(settings, "get"):  # `ncm train resume=... executor=ray` sets the key, not the group
        raise NcmError(f"executor={settings} is not an executor config (conf/executor/); a resumed run keeps "
                       "the executor it began with")
    name = str(settings.get("name"))
    if name not in EXECUTORS:
        raise NcmError(f"executor={name!r} is not one of {', '.join(EXECUTORS)}")
    if name != "ray":
        return
    import_ray()
    checks = {
        "cpus_per_task": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0,
        "max_retries": lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= -1,
        "object_store_mb": lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 75,
        "poll_s": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0,
    }
    needs = {"cpus_per_task": "a number > 0", "max_retries": "an integer >= -1 (-1: no limit)",
             "object_store_mb": "an integer >= 75 (Ray's minimum)", "poll_s": "a number > 0"}
    for key, ok in checks.items():
        if not ok(settings.get(key)):
            raise NcmError(f"executor.{key} must be {needs[key]}, got {settings.get(key)!r}")


def open_executor(settings, workers: int, initializer: Callable[[], None] | None = None):
    """The executor ``settings`` (``cfg.executor``, a DictConfig or a plain dict) names, for
    ``workers`` jobs at once; ``initializer()`` runs once in each worker process before its first job."""
    check_settings(settings)
    workers = max(1, int(workers))
    if str(settings.get("name")) == "ray":
        return RayExecutor(settings, workers, initializer)
    return ProcessExecutor(workers, initializer) if workers > 1 else InProcessExecutor()


class InProcessExecutor:
    """The jobs one after another in this process (``executor=process`` with one worker)."""

    workers = 1
    local_files = True
    description = ""  # the default: not worth a word in the run's header line

    def imap_unordered(self, fn, jobs: Sequence[tuple], on_start=None) -> Iterator[tuple[int, Any]]:
        for index, args in enumerate(jobs):
            if on_start is not None:
                on_start(index)
            yield index, fn(*args)

    def close(self, now: bool = False) -> None:
        pass


class ProcessExecutor:
    """``workers`` spawned processes (spawn, not fork: no copied locks or torch thread pools),
    kept until ``close``."""

    local_files = True

    def __init__(self, workers: int, initializer=None):
        self.workers = workers
        self.description = f"{workers} worker processes"
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=initializer)

    def imap_unordered(self, fn, jobs: Sequence[tuple], on_start=None) -> Iterator[tuple[int, Any]]:
        futures = {self._pool.submit(fn, *args): index for index, args in enumerate(jobs)}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                yield futures[future], future.result()

    def close(self, now: bool = False) -> None:
        if self._pool is None:
            return
        if now:
            from ncm_cli.experiments.runio import stop_pool

            stop_pool(self._pool)
        else:
            self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = None


# Initializers that already ran in this (Ray worker) process.
_INITIALISED: set[str] = set()


def ncm_job(fn, initializer, cwd: str, *args):
    """One job in a Ray worker process. Ray keeps its workers for many tasks, so ``initializer``
    runs once per process, as a process pool's does."""
    # A cluster's workers start where `ray start` ran; relative paths in the config (scene files,
    # checkpoints) name files under the driver's directory, which a shared filesystem (or the same
    # checkout on every node) has at the same path. Without it they stay missing: bad input, one line.
    if os.getcwd() != cwd and os.path.isdir(cwd):
        os.chdir(cwd)
    if initializer is not None:
        key = f"{initializer.__module__}.{initializer.__qualname__}"
        if key not in _INITIALISED:
            initializer()
            _INITIALISED.add(key)
    try:
        result = fn(*args)
    except NcmError as exc:
        exc.node = socket.gethostname()  # travels with the error: "missing" may hold on one node only
        raise
    # As pickled bytes: Ray would hand numpy arrays back as read-only views that pin the result in
    # its (small) object store for as long as they live; unpickled here, they are ordinary arrays.
    return pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL)


def _lost_errors(ray) -> tuple[type, ...]:
    """Ray's errors for a job that ended without an answer: its worker process died (killed, out
    of memory), its node or the cluster went away, or someone else cancelled it. Looked up by name:
    the set differs a little between Ray releases."""
    names = ("WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError", "OutOfMemoryError", "OutOfDiskError",
             "ObjectLostError", "TaskCancelledError", "TaskUnschedulableError", "RaySystemError", "RpcError")
    return tuple(getattr(ray.exceptions, n) for n in names if isinstance(getattr(ray.exceptions, n, None), type))


def ray_failure(exc: BaseException, ray) -> BaseException:
    """What a failed Ray job raises here: bad input met on a worker (a scene file missing on that
    node) as its one-line ``NcmError``; a lost worker or node as ``WorkerLost``; anything else (a
    bug) as Ray's error, whose message carries the worker's traceback."""
    lost = _lost_errors(ray)
    cause = getattr(exc, "cause", None) if isinstance(exc, ray.exceptions.RayTaskError) else exc
    if isinstance(cause, NcmError):
        node = getattr(cause, "node", None)
        return NcmError(f"{cause} (on the Ray node {node})") if node and node != socket.gethostname() else cause
    if isinstance(cause, lost):
        return WorkerLost(f"{type(cause).__name__}: {first_line(cause)}")
    return exc


class RayExecutor:
    """One Ray task per job. Connects to ``settings.address`` or starts a private local Ray with
    ``workers`` x ``cpus_per_task`` CPUs (shut down again by ``close``); a Ray this process is
    already connected to is used as it is (and left running)."""

    local_files = False

    def __init__(self, settings, workers: int, initializer=None):
        ray = import_ray()
        self._ray = ray
        self._initializer = initializer
        self._poll_s = float(settings.get("poll_s"))
        self._lost = _lost_errors(ray)
        self._pending: dict = {}
        self._owner = not ray.is_initialized()
        address = settings.get("address")
        if self._owner:
            self._connect(settings, workers, address)
        self._task = ray.remote(ncm_job).options(
            num_cpus=float(settings.get("cpus_per_task")), max_retries=int(settings.get("max_retries")),
        )
        cpus = int(ray.cluster_resources().get("CPU", 0))
        nodes = sum(1 for node in ray.nodes() if node.get("Alive"))
        where = "a local Ray" if not address else f"the Ray cluster at {address}"
        self.workers = max(1, int(cpus // float(settings.get("cpus_per_task"))))
        self.description = f"{where} ({cpus} CPUs on {nodes} node(s))"

    def _connect(self, settings, workers: int, address) -> None:
        ray = self._ray
        common = {"log_to_driver": bool(settings.get("log_to_driver")), "logging_level": logging.WARNING}
        # ray.init installs its own SIGTERM handler (exit at once); ncm's stops like Ctrl-C and
        # says how to resume, so it is put back.
        main = threading.current_thread() is threading.main_thread()
        handler = signal.getsignal(signal.SIGTERM) if main else None
        try:
            if address:
                ray.init(address=str(address), **common)
            else:
                if not settings.get("usage_stats"):
                    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"  # read by the Ray processes started below
                # address="local": a new private instance, even where $RAY_ADDRESS names a cluster.
                ray.init(address="local", num_cpus=workers * float(settings.get("cpus_per_task")),
                         include_dashboard=False, object_store_memory=int(settings.get("object_store_mb")) * MIB,
                         **common)
        except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
            where = f"executor.address={address}" if address else "a local Ray"
            raise NcmError(f"{where}: Ray did not start or connect ({first_line(exc)})") from None
        finally:
            if main and handler is not None:
                signal.signal(signal.SIGTERM, handler)

    def imap_unordered(self, fn, jobs: Sequence[tuple], on_start=None) -> Iterator[tuple[int, Any]]:
        ray = self._ray
        cwd = os.getcwd()
        shared: dict[int, Any] = {}

        def travel(arg):
            # What jobs share (a sweep's config, an update's weights) goes to the object store
            # once instead of with every task; Ray hands the task the value.
            if isinstance(arg, (dict, bytes)):
                if id(arg) not in shared:
                    shared[id(arg)] = ray.put(arg)
                return shared[id(arg)]
            return arg

        for index, args in enumerate(jobs):
            self._pending[self._task.remote(fn, self._initializer, cwd, *[travel(a) for a in args])] = index
        while self._pending:
            for ref in self._ready():
                index = self._pending.pop(ref)
                yield index, self._result(ref)

    def _ready(self) -> list:
        ray = self._ray
        refs = list(self._pending)
        try:
            ready, _ = ray.wait(refs, num_returns=1, timeout=self._poll_s)
            stop.raise_if_requested()  # a SIGTERM whose KeyboardInterrupt Ray's code swallowed
            if ready:
                ready, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
        except self._lost as exc:
            raise ray_failure(exc, ray) from None
        return ready

    def _result(self, ref):
        try:
            return pickle.loads(self._ray.get(ref))
        except (self._ray.exceptions.RayTaskError, *self._lost) as exc:
            failure = ray_failure(exc, self._ray)
            if failure is exc:
                raise
            raise failure from None

    def close(self, now: bool = False) -> None:
        ray = self._ray
        if now:
            for ref in list(self._pending):
                try:
                    ray.cancel(ref, force=True)  # force: end the worker running it, not just the queue
                except Exception:  # noqa: BLE001 - the task may have ended or its node gone meanwhile
                    pass
        self._pending.clear()
        if self._owner and ray.is_initialized():
            ray.shutdown()
        self._owner = False
