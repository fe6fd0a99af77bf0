"""Exceptions that mean "the input is wrong", turned into exit code 2 by the CLI."""


class InputError(ValueError):
    """Bad input or usage: the message names the problem and the fix, on one line."""
