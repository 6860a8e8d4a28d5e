"""A stop request (SIGTERM, or Ctrl-C: ``ncm_cli.cli`` routes both here) that cannot be lost.

The signal handler raises KeyboardInterrupt wherever the main thread is. If that happens inside
code that swallows exceptions (a ``__del__`` run by the garbage collector, a C extension that
clears errors), the interrupt is gone and the run would go on to its end. The flag set here
outlives it, and the episode loop raises the interrupt again at its next step. If it happens
inside a C extension's callback into Python (numba's dispatcher unpickling a constant), the
extension raises its own error with the interrupt as the cause: ``is_interrupt`` tells such an
error from a real one.

Inside an episode (``deferred``) the signal only sets the flag, and the loop stops at its next
step: an interrupt raised at an arbitrary point there can land while numba loads or compiles a
function, which once ended a run with a segmentation fault instead of the resume line. A second
signal while the first is pending raises at once (a step that never ends can still be stopped).
This holds in the process that runs ``ncm``: pool workers (``--jobs`` > 1) keep Python's own
Ctrl-C handler, and a terminal's Ctrl-C reaches them too; the main process then ends the pool,
so a worker that dies of it loses nothing already written.
"""

from __future__ import annotations

from contextlib import contextmanager

_requested = False
_deferring = 0


def request() -> None:
    global _requested
    _requested = True


def clear() -> None:
    global _requested
    _requested = False


def on_signal() -> None:
    """The signal handler's work: note the request; raise KeyboardInterrupt now unless an
    episode defers it (and no earlier request is still pending)."""
    pending = _requested
    request()
    if pending or not _deferring:
        raise KeyboardInterrupt


@contextmanager
def deferred():
    """A stop request inside this block waits for the next ``raise_if_requested``."""
    global _deferring
    _deferring += 1
    try:
        yield
    finally:
        _deferring -= 1


def raise_if_requested() -> None:
    if _requested:
        raise KeyboardInterrupt


def is_interrupt(exc: BaseException | None) -> bool:
    """``exc`` is a KeyboardInterrupt or was raised because of one (its cause or context chain)."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False
