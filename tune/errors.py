"""The CLI's one error type: bad input, reported on one line with exit status 2."""


class CliError(Exception):
    """Bad command-line input; the message names the bad value and what is allowed."""
