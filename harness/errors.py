"""Errors the CLI turns into exit codes."""


class UsageError(Exception):
    """The user asked for something that cannot be done as asked (exit code 2)."""

