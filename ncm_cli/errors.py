"""The exception types the CLI turns into one line on stderr instead of a traceback.

``NcmError``: the user gave us bad input (exit code 2). ``RunAborted``: a long run was stopped
from outside (exit code 1), with its finished work kept. Anything else is a bug and keeps its
traceback.
"""


class NcmError(Exception):
    """Bad input: a wrong override, a missing or corrupt scene, checkpoint or log."""


EXIT_BAD_INPUT = 2


class RunAborted(Exception):
    """A run stopped by something outside the input, such as a worker process that was killed or
    ran out of memory. What was finished is on disk; the message says how to resume."""


EXIT_RUN_ABORTED = 1


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type name if it has none): library errors
    span many lines, and bad input gets one."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
