"""Typed, field-naming access to a parsed spec document (builder/spec.py), and SpecError."""

from __future__ import annotations

import math
import re
from pathlib import Path

from graspdb.errors import GraspdbError, shown

_LABEL = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


class SpecError(GraspdbError):
    """A build spec that cannot be built: names the field, the problem and what is valid."""

    def __init__(self, source: str, field: str, problem: str, valid: str):
        self.source, self.field, self.valid = source, field, valid
        super().__init__(f"{source}: {field}: {problem}; valid: {valid}")


class FieldReader:
    """Typed access to one mapping of the document, every error naming the field."""

    def __init__(self, source: str, where: str, doc, allowed: tuple[str, ...]):
        self.source, self.where = source, where
        if not isinstance(doc, dict):
            self.fail("", f"a {type(doc).__name__} ({doc!r})", f"a mapping with keys "
                      f"{', '.join(allowed)}")
        unknown = sorted(set(map(str, doc)) - set(allowed))
        if unknown:
            self.fail(unknown[0], "unknown key", ", ".join(allowed))
        self.doc = doc

    def field(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where and key else (self.where or key)

    def fail(self, key: str, problem: str, valid: str):
        raise SpecError(self.source, self.field(key) or "(top level)", problem, valid)

    def number(self, key, value, valid: str, ok=lambda x: True) -> float:
        try:  # an integer beyond float's range (400 digits) is refused, not an OverflowError
            x = float(value) if isinstance(value, int | float) and \
                not isinstance(value, bool) else math.nan
        except OverflowError:
            x = math.nan
        if not math.isfinite(x) or not ok(x):
            self.fail(key, shown(value), valid)
        return x

    def integer(self, key, value, lo: int, hi: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            self.fail(key, f"{value!r}", f"an integer {lo}..{hi}")
        return int(value)

    def boolean(self, key, value) -> bool:
        if not isinstance(value, bool):
            self.fail(key, f"{value!r}", "true or false")
        return value

    def text(self, key, value, valid: str = "a string") -> str:
        if not isinstance(value, str) or not value:
            self.fail(key, f"{value!r}", valid)
        return value

    def numbers(self, key, value, valid: str, ok, n: int | None = None) -> tuple:
        if not isinstance(value, list | tuple) or not value or (n and len(value) != n):
            self.fail(key, f"{value!r}", f"a list of {n or 'one or more'} numbers, each {valid}")
        out = tuple(self.number(f"{key}[{i}]", v, valid, ok) for i, v in enumerate(value))
        if n is None and len(set(out)) != len(out):
            self.fail(key, f"{list(value)!r} repeats a value", "distinct numbers")
        return out

    def path(self, key, value, base: Path, what: str) -> Path:
        p = Path(self.text(key, value, f"the path of {what}"))
        p = (base / p).resolve() if not p.is_absolute() else p
        if not p.is_file():
            self.fail(key, f"no such file {str(p)!r}", f"an existing {what} (relative paths "
                      f"start at {base})")
        return p

    def label(self, key, value) -> str:
        if not isinstance(value, str) or not _LABEL.fullmatch(value):
            self.fail(key, f"{value!r}", "a name of letters, digits, _ . - (it names the "
                      "library file)")
        return value
