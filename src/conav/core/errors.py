"""Errors with messages meant for users: they name the file or field and the problem."""


class ConavError(Exception):
    """Base class of every error conav raises on purpose."""


class InputError(ConavError, ValueError):
    """Bad user input: a missing or malformed file, an unknown name, a bad argument."""
