"""What a writer hands the library: one trial as plain values per column, checked against
the column schema (databases/schema.py) before anything reaches the journal.

The library knows nothing of the code that produced a trial (the builder's solver and
verifier): a ``TrialRecord`` carries the values, the library checks their names, types,
shapes and finiteness, and refuses a bad record with what was wrong and what is valid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from graspdb.databases.schema import GRASP_COLUMNS, TRIAL_COLUMNS, Column, LibraryError

#: the status of a trial that was not solved (builder/synth.not_attempted): no solve time
NOT_ATTEMPTED = "Not_Attempted"
#: columns the library fills itself: the trial's key and its grasp row, the grasp's trial
#: row and cluster label
TRIAL_FIELDS = tuple(c for c in TRIAL_COLUMNS if c.name not in ("key", "grasp"))
GRASP_FIELDS = tuple(c for c in GRASP_COLUMNS if c.name not in ("trial", "cluster"))
#: trial columns a failed solve may leave non-finite (IPOPT's figures of a diverged run)
NONFINITE_OK = frozenset({"constraint_violation", "normalised_objective", "epsilon",
                          "palm_position", "palm_quaternion_xyzw", "joint_positions"})


@dataclass(frozen=True)
class TrialRecord:
    """One trial: the hand it is of, its /trials values and, when verified, its /grasps
    values (object frame, SI units; see databases/README.md for every column)."""

    hand: str
    joint_names: tuple[str, ...]  # J
    finger_names: tuple[str, ...]  # F
    trial: Mapping = field(repr=False)  # TRIAL_FIELDS name → value
    grasp: Mapping | None = field(default=None, repr=False)  # GRASP_FIELDS; None: unverified

    @property
    def verified(self) -> bool:
        return bool(self.trial.get("verified"))


def _plain(value, c: Column, shape: tuple[int, ...], where: str, finite: bool):
    """``value`` as the plain Python value the journal and HDF5 store, or a LibraryError."""
    if c.kind == "str":
        if not isinstance(value, str):
            raise LibraryError(f"{where}: {c.name} is {type(value).__name__}; valid: a str")
        return value
    if c.kind == "bool":
        if not isinstance(value, bool | np.bool_):
            raise LibraryError(f"{where}: {c.name} is {value!r}; valid: true or false")
        return bool(value)
    try:
        a = np.asarray(value, dtype=float)
    except OverflowError:  # a 400-digit integer
        raise LibraryError(f"{where}: {c.name} is beyond a float's range; valid: finite "
                           "numbers") from None
    except (TypeError, ValueError):
        raise LibraryError(f"{where}: {c.name} is not numeric; valid: numbers of shape "
                           f"{shape}") from None
    if a.shape != shape:
        raise LibraryError(f"{where}: {c.name} has shape {a.shape}; valid: {shape}"
                           + (f" ({', '.join(map(str, c.shape))})" if c.shape else ""))
    if c.kind == "i8":
        if not (np.all(np.isfinite(a)) and np.all(a == np.round(a))):
            raise LibraryError(f"{where}: {c.name} is {value!r}; valid: an integer")
        return int(a) if not shape else a.astype(int).tolist()
    if finite and not np.all(np.isfinite(a)):
        raise LibraryError(f"{where}: {c.name} holds NaN or infinity; valid: finite numbers"
                           + (f" ({c.units})" if c.units and c.units != "1" else ""))
    return float(a) if not shape else a.tolist()


def checked(values: Mapping, columns: tuple[Column, ...], J: int, F: int, where: str,
            nonfinite_ok: frozenset = frozenset()) -> dict:
    """``values`` checked against ``columns``: exactly their names, each of its kind and
    shape (J joints, F fingers), finite unless listed in ``nonfinite_ok``."""
    names = [c.name for c in columns]
    missing = [n for n in names if n not in values]
    extra = sorted(set(values) - set(names))
    if missing or extra:
        raise LibraryError(f"{where}: " + "; ".join(
            s for s in (f"missing {missing}" if missing else "",
                        f"unknown {extra}" if extra else "") if s)
            + f"; valid columns: {', '.join(names)}")
    return {c.name: _plain(values[c.name], c, c.row_shape(J, F), where,
                           c.name not in nonfinite_ok) for c in columns}


def check_record(record: TrialRecord, J: int, F: int) -> tuple[dict, dict | None]:
    """The trial's and the grasp's column values, checked (a verified trial needs a grasp,
    an unverified one has none)."""
    trial = checked(record.trial, TRIAL_FIELDS, J, F, "trial record", NONFINITE_OK)
    if trial["verified"] != (record.grasp is not None):
        raise LibraryError("trial record: verified is "
                           f"{trial['verified']} but a grasp is {'' if record.grasp else 'not '}"
                           "given; valid: grasp values exactly for a verified trial")
    grasp = None if record.grasp is None else checked(record.grasp, GRASP_FIELDS, J, F,
                                                      "grasp record")
    if grasp is not None and not math.isclose(
            float(np.linalg.norm(grasp["palm_quaternion_xyzw"])), 1.0, abs_tol=1e-3):
        raise LibraryError("grasp record: palm_quaternion_xyzw is not a unit quaternion "
                           "(x, y, z, w)")
    return trial, grasp
