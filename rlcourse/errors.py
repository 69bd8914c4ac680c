"""Errors that the course reports to a person, without a traceback."""


class UsageError(Exception):
    """A mistake in what a person gave: the message names the problem and the fix.

    The ``rlcourse`` command prints it and exits with status 2.
    """


class InvalidValue(UsageError, ValueError):
    """An argument of the right type but outside its allowed range (`rlcourse.validate`).

    A `ValueError` for the library's callers, a `UsageError` for the command line.
    """


class InvalidType(UsageError, TypeError):
    """An argument of the wrong type, e.g. ``1.5`` or ``True`` for a count (`rlcourse.validate`).

    A `TypeError` for the library's callers, a `UsageError` for the command line.
    """
