"""One error family for every stage, in the library's own terms: the CLI renders flag spellings.

A message may name a parameter in backticks (`salvage`); an error about one parameter's value
carries ``parameter`` and ``value``, so the CLI can say ``--trace-ids 0,0: ...`` while a library
user reads ``trace_ids=[0, 0]: ...``.
"""

from __future__ import annotations


class FerlError(Exception):
    """A user-facing failure: bad input data (exit 1) unless a subclass says otherwise."""

    exit_code = 1

    def __init__(self, message: str, *, parameter: str | None = None, value: object = None) -> None:
        super().__init__(message)
        self.message = message
        self.parameter = parameter
        self.value = value

    def __str__(self) -> str:
        if self.parameter is None:
            return self.message
        return f"{self.parameter}={self.value!r}: {self.message}"


class UsageError(FerlError):
    """The command line itself is wrong (an unknown option value, a missing argument)."""

    exit_code = 2


class RecordingError(FerlError):
    """A recording cannot be read or does not hold what was asked for."""


class ArtefactError(FerlError):
    """An artefact is missing, malformed or of the wrong kind."""


class KinematicsError(FerlError):
    """A robot model or a joint configuration is unusable."""


class FeatureError(FerlError):
    """Feature learning cannot proceed on the given data or options."""


class EvaluationError(FerlError):
    """Evaluation inputs are inconsistent."""
