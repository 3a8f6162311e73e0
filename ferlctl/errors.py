"""One error family for every stage: the CLI turns these into one-line messages and exit codes."""

from __future__ import annotations


class FerlError(Exception):
    """A user-facing failure: bad input data (exit 1) unless a subclass says otherwise."""

    exit_code = 1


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
