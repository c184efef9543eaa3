"""Checks every layer repeats on numbers from outside (files, payloads, arguments): finite
numbers, vectors, unit quaternions (x, y, z, w) and point arrays, each refused with the field
and what is valid (graspdb.errors.InvalidValueError)."""

from __future__ import annotations

import json
import math

import numpy as np

from graspdb.errors import InvalidValueError

#: a quaternion's length may be 1 ± this (it is normalised); float32 round trips stay inside
UNIT_TOLERANCE = 1e-3


def is_real(v) -> bool:
    """An int or float (numpy's too), not a bool (an int subclass) and not a str."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def finite_number(value, field: str) -> float:
    """``value`` as a finite float; a bool, a str, NaN, ±inf or an int beyond float's range
    (a 400-digit integer) is refused."""
    if not is_real(value):
        raise InvalidValueError(field, value, "a finite number")
    try:
        x = float(value)
    except OverflowError:
        raise InvalidValueError(field, value, "a finite number (this one is beyond a "
                                "float's range)") from None
    if not math.isfinite(x):
        raise InvalidValueError(field, value, "a finite number")
    return x


def finite_vector(value, field: str, n: int = 3) -> tuple[float, ...]:
    """A list or tuple of ``n`` finite numbers, as floats."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise InvalidValueError(field, value, f"a list of {n} finite numbers")
    try:
        return tuple(finite_number(v, field) for v in value)
    except InvalidValueError:
        raise InvalidValueError(field, value, f"a list of {n} finite numbers") from None


def unit_quaternion(value, field: str = "quaternion_xyzw") -> tuple[float, ...]:
    """Four finite numbers x, y, z, w of length 1 ± UNIT_TOLERANCE, normalised (a unit one
    keeps its bits, so that parsing what was written gives back the same numbers)."""
    q = finite_vector(value, field, 4)
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise InvalidValueError(field, list(q), f"a unit quaternion x y z w (its length is "
                                f"{norm:.6g}; allowed 1 ± {UNIT_TOLERANCE})")
    if abs(norm - 1.0) < 1e-12:
        return q
    return tuple(v / norm for v in q)


def as_points(p, what: str = "points") -> np.ndarray:
    """(N, 3) float array of finite points (a single (3,) point becomes (1, 3))."""
    a = np.asarray(p, dtype=float)
    a = a.reshape(1, 3) if a.shape == (3,) else a
    if a.ndim != 2 or a.shape[1] != 3:
        raise InvalidValueError(what, f"array of shape {np.shape(p)}", "shape (3,) or (N, 3)")
    if not np.all(np.isfinite(a)):
        raise InvalidValueError(what, "non-finite values", "finite coordinates in metres")
    return a


#: the longest name a payload may give (a frame, a pose's source): names, not documents
MAX_NAME_CHARS = 256


class PayloadError(InvalidValueError):
    """A network payload refused before its fields are read: ``reason`` is ``too_large``,
    ``not_utf8`` or ``not_json``."""

    def __init__(self, what: str, reason: str, shown: str, valid: str):
        self.reason = reason
        super().__init__(what, shown, valid)


def decode_json(payload, what: str, max_bytes: int):
    """The JSON value of ``payload`` (bytes or str) of at most ``max_bytes`` bytes of strict
    UTF-8, or a PayloadError: too large, not UTF-8 (no silent replacement), not JSON or
    nested too deeply (Python's recursion limit)."""
    raw = payload.encode("utf-8") if isinstance(payload, str) else bytes(payload)
    if len(raw) > max_bytes:
        raise PayloadError(what, "too_large", f"{len(raw)} bytes", f"at most {max_bytes} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PayloadError(what, "not_utf8", f"invalid UTF-8 at byte {exc.start}",
                           "UTF-8 text") from None
    try:
        # NaN and Infinity tokens (not JSON, but Python writes them) parse to floats, so
        # that the field checks name the field that holds them
        return json.loads(text)
    except RecursionError:
        raise PayloadError(what, "not_json", "nested too deeply",
                           "a JSON object of ordinary depth") from None
    except ValueError as exc:
        raise PayloadError(what, "not_json", text[:80], f"JSON ({exc})") from None


def short_name(value, field: str) -> str:
    """A non-empty string of at most MAX_NAME_CHARS characters."""
    if not isinstance(value, str) or not value or len(value) > MAX_NAME_CHARS:
        raise InvalidValueError(field, value, f"a non-empty name of at most {MAX_NAME_CHARS} "
                                "characters")
    return value
