"""The exceptions of coincide: every error the library reports is one of these two, with
the Rust error's parts as attributes."""

from __future__ import annotations

from typing import Any


class CoincideError(Exception):
    """An error of coincide.

    Attributes:
        message: what was wrong and what to do, as the command line prints it after
            ``error:``.
        kind: the error's kind (``out_of_range``, ``conflict``, ``config``, ``run``,
            ``record``, ``recording``, ...), or ``None`` for a refused option.
        fields: every part of the error by name (``name``, ``value``, ``expected`` for
            an option out of range; ``pose_deg`` where a run stopped; ``path``...), also
            set as attributes.
    """

    message: str
    kind: str | None
    fields: dict[str, Any]

    def __init__(self, message: str, **fields: Any) -> None:
        super().__init__(message)
        self.message = message
        self.kind = fields.pop("kind", None)
        self.fields = dict(fields)
        for key, value in fields.items():
            setattr(self, key, value)


class BadInput(CoincideError, ValueError):
    """The caller's input was refused: an unknown keyword, a value of the wrong type or out
    of range, NaN, a file that is not what it should be. ``coincide`` exits with status 2
    for the same input, with the same message."""


class RunError(CoincideError, RuntimeError):
    """A run that failed: a refused motion, a rig or link error, an output that could not
    be written. ``coincide`` exits with status 1 for it."""
