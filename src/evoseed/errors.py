"""Errors a user can fix (a bad config, a missing file, ...), as opposed to bugs.

The CLI catches `EvoseedError`, prints `str(err)` as one line and exits with `err.exit_code`,
so a message must say everything needed to fix the problem, in one line, with no traceback.
"""


class EvoseedError(Exception):
    """An error the user can fix; the CLI prints str(err) as one line and exits with `exit_code`.

    ``quiet`` marks a copy of an error that every MPI rank raised alike: only rank 0 prints it.
    """

    exit_code = 2
    quiet = False
    is_error = True  # False: an outcome the user asked for (a stop), printed without "error:"

    def __init__(self, message: str = "", exit_code: int | None = None):
        super().__init__(message)
        if exit_code is not None:
            self.exit_code = exit_code


class ConfigError(EvoseedError):
    """A config file that cannot be read or holds a bad or unsupported value."""


class StopRequested(EvoseedError):
    """The run stopped as asked (SIGINT/SIGTERM): not a failure, but a non-zero exit (128 + signal)."""

    is_error = False


def one_line(err: BaseException | str, limit: int = 300) -> str:
    """``err``'s text on one line (whitespace runs made one space), at most ``limit`` characters: for
    messages that quote an exception raised by other code."""
    return " ".join(str(err).split())[:limit]
