"""The one exception type for bad user input.

The CLI turns it into a one-line message and exit status 2; library callers can
catch it (it is a :class:`ValueError`).
"""

__all__ = ["JdrInputError"]


class JdrInputError(ValueError):
    """Bad input: a file that is missing or corrupt, a shape that does not match, an unknown name.

    The message names the file (or argument) and the problem.
    """
