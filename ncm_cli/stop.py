"""A stop request (SIGTERM) that cannot be lost.

The signal handler raises KeyboardInterrupt wherever the main thread is. If that happens inside
code that swallows exceptions (a ``__del__`` run by the garbage collector, a C extension that
clears errors), the interrupt is gone and the run would go on to its end. The flag set here
outlives it, and the episode loop raises the interrupt again at its next step.
"""

from __future__ import annotations

_requested = False


def request() -> None:
    global _requested
    _requested = True


def clear() -> None:
    global _requested
    _requested = False


def raise_if_requested() -> None:
    if _requested:
        raise KeyboardInterrupt
