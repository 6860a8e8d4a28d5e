"""The one exception type that means "the user gave us bad input".

The CLI turns it into a single line on stderr and exit code 2; anything else is a bug and
keeps its traceback.
"""


class NcmError(Exception):
    """Bad input: a wrong override, a missing or corrupt scene, checkpoint or log."""


EXIT_BAD_INPUT = 2
