"""The one exception root of the package and its subclasses.

The CLI turns any :class:`LsmetroError` into one ``error: ...`` line and exit code 1.
"""
from __future__ import annotations


class LsmetroError(Exception):
    """Root of every error this package raises on purpose."""


class InputError(LsmetroError, ValueError):
    """A numeric argument with the wrong shape, dtype or value."""

    def __init__(self, name: str, expected: str, got: object):
        self.name, self.expected, self.got = name, expected, got
        super().__init__(f'{name}: expected {expected}, got {got}')


class FileFormatError(LsmetroError):
    """A file (scenario, instrument, calibration, field, bag) that cannot be used."""

    def __init__(self, path: object, problem: str, key: str | None = None):
        self.path, self.problem, self.key = str(path), problem, key
        where = f'{path}' + (f': key {key!r}' if key else '')
        super().__init__(f'{where}: {problem}')


class DegenerateError(LsmetroError):
    """An estimation problem that is not determined by its data (names the culprit)."""


class ConvergenceError(LsmetroError):
    """An iterative solver that did not converge."""


class PoorlyDetermined(DegenerateError):
    """An estimate that its data leave (nearly) undetermined in some direction: the message
    says "poorly determined", names the direction and the data that would fix it.
    ``result`` holds the estimate where one exists (``--accept-poorly-determined``)."""

    def __init__(self, what: str, direction: str, remedy: str = '', *, detail: str = '',
                 result: object = None):
        self.what, self.direction, self.remedy, self.result = what, direction, remedy, result
        msg = f'{what} poorly determined: {direction}' + (f' ({detail})' if detail else '')
        super().__init__(msg + (f'; {remedy}' if remedy else ''))
