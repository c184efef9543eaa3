"""One root exception with narrow subclasses; every message says what was wrong and what is valid."""

from __future__ import annotations

from collections.abc import Iterable


def shown(value: object, limit: int = 120) -> str:
    """``repr(value)``, cut to ``limit`` characters: a message never carries a whole
    hostile payload (a 5 MiB string, a 400-digit number) back to whoever sent it."""
    try:
        text = repr(value)
    except ValueError:  # an int too long for repr (Python's digit limit)
        return f"<{type(value).__name__} too long to show>"
    return text if len(text) <= limit else f"{text[:limit - 20]}… ({len(text)} characters)"


class GraspdbError(Exception):
    """Root of every error graspdb raises on purpose."""


class UnknownNameError(GraspdbError, KeyError):
    """A name (hand, object, joint, link, option) that does not exist."""

    def __init__(self, kind: str, name: object, valid: Iterable[str]):
        self.kind, self.name, self.valid = kind, name, sorted(valid)
        super().__init__(f"unknown {kind} {name!r}; valid: {', '.join(self.valid) or '(none)'}")

    def __str__(self) -> str:  # KeyError would otherwise quote the whole message
        return self.args[0]


class InvalidValueError(GraspdbError, ValueError):
    """A number or array outside its valid domain (NaN, wrong sign, wrong shape)."""

    def __init__(self, field: str, value: object, valid: str):
        self.field, self.value, self.valid = field, value, valid
        super().__init__(f"invalid {field}: {shown(value)}; valid: {valid}")


class HandModelError(GraspdbError):
    """A hand description that is inconsistent (bad tree, coupling loop, unknown link)."""


class SolverError(GraspdbError):
    """The optimiser could not be built or run (not: a start that did not converge)."""
