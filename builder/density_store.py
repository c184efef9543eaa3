"""The grasp density of a library, fitted at build time and stored in its ``/density`` group.

Convention (``graspdb.density/1``), for the runtime service and any other reader:

* ``/density`` holds exactly ``GraspDensity.to_arrays()`` (runtime/density.py) as datasets —
  ``weights``, ``means``, ``covariances``, ``feature_mean``, ``feature_scale``,
  ``joint_lower``, ``joint_upper`` — and ``attributes_json``, a scalar UTF-8 string dataset
  (to_arrays gives it as bytes; it is stored as a string, which from_arrays reads alike).
* Group attributes: ``schema`` = "graspdb.density/1", ``criterion`` (the information
  criterion that chose K: "bic"), ``n_grasps`` (the distinct verified grasps it was fitted
  to: one row per group of copies, builder/copies.py), ``n_rows`` (the /grasps rows),
  ``n_components``, ``features`` (how a grasp is encoded), ``rows`` (which rows).
* Features are ``runtime.features.encode(palm_position, palm_quaternion_xyzw,
  joint_positions)`` of /grasps, object frame; joint names and limits are the hand's, so
  samples are clipped to the limits.

Read it back with::

    GraspDensity.from_arrays(lib.read_group("density")[0])

With fewer than 2 distinct verified grasps no density can be fitted: no ``/density`` group is written,
and the build summary says why.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspdb.builder.copies import first_of_groups, table_groups
from graspdb.runtime.density import DENSITY_GROUP as GROUP, DENSITY_SCHEMA as SCHEMA

CRITERION = "bic"


@dataclass(frozen=True)
class DensityOutcome:
    stored: bool
    n_grasps: int
    n_components: int = 0
    note: str = ""


def grasp_features(table) -> np.ndarray:
    """(N, 9 + J) features of a GraspTable."""
    from graspdb.runtime.features import encode

    J = len(table.joint_names)
    return encode(table.palm_position.reshape(-1, 3),
                  table.palm_quaternion_xyzw.reshape(-1, 4),
                  table.joint_positions.reshape(-1, J))


def fit_and_store(lib, hand) -> DensityOutcome:
    """Fit the density of an "a"-mode library's verified grasps and write ``/density``."""
    from graspdb.builder.density_fit import fit_grasp_density_report
    from graspdb.runtime.density import JSON_KEY

    table = lib.grasps()
    rows = len(table)
    # one row per distinct grasp: a start that holds in several cells is stored once per
    # cell, often as the very same grasp, and would weigh as many times (builder/copies.py)
    keep = first_of_groups(table_groups(table))
    N = len(keep)
    if N < 2:
        return DensityOutcome(False, N, 0, f"no density: {N} distinct verified grasp(s) "
                                           f"({rows} rows), a fit needs at least 2")
    joints = [hand.joint(n) for n in table.joint_names]
    fit = fit_grasp_density_report(
        grasp_features(table)[keep], criterion=CRITERION, threads=1,
        joint_names=tuple(table.joint_names),
        joint_lower=np.array([j.lower for j in joints], float),
        joint_upper=np.array([j.upper for j in joints], float))
    arrays = fit.density.to_arrays()
    raw = arrays[JSON_KEY]
    raw = raw.item() if isinstance(raw, np.ndarray) else raw
    arrays[JSON_KEY] = np.array(raw.decode("utf-8") if isinstance(raw, bytes) else raw)
    k = int(fit.density.metadata.get("n_components", len(fit.density.weights)))
    lib.write_group(GROUP, arrays, {
        "schema": SCHEMA, "criterion": CRITERION, "n_grasps": N, "n_rows": rows,
        "n_components": k,
        "features": "runtime.features.encode: palm position | 6-D rotation | joint angles",
        "rows": "one per distinct grasp (builder/copies.py: copies within 1e-6 are one)"})
    return DensityOutcome(True, N, k, f"density: {k} component(s) by {CRITERION.upper()} "
                                      f"over {N} distinct of {rows} rows")


