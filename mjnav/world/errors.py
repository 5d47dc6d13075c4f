"""Errors that are the user's to fix: the CLI prints them as one line, exit code 2."""


class UserError(Exception):
    """A bad argument, a missing file, an incompatible checkpoint, no GL backend."""
