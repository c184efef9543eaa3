"""A reply's JSON from a query's selection of stored grasps and its sampled ones: the head
(schema, library, pose source, counts, ranking, sampling statistics) and the grasps, merged
by palm distance when the query sampled; numpy and json only."""

from __future__ import annotations

import json

from graspdb.runtime.query import REPLY_SCHEMA, QueryError
from graspdb.runtime.selection import grasp_json


def merge(stored: list[tuple[float, str]], sampled: list[tuple[float, str]],
          n: int) -> list[str]:
    """The ``n`` nearest of stored and sampled grasps ((distance, JSON) each), nearest
    first; on a tie the stored grasp first."""
    both = [(d, 0, i, text) for i, (d, text) in enumerate(stored)] + \
           [(d, 1, i, text) for i, (d, text) in enumerate(sampled)]
    both.sort(key=lambda x: (x[0], x[1], x[2]))
    return [text for *_, text in both[:n]]


def reply_body(lib, query, pose, source, sel, sampled, sampling) -> tuple[str, str]:
    """(head JSON object, the grasps' JSON objects joined by ", "); QueryError
    ``no_feasible_grasp`` when neither a stored nor a sampled grasp is left."""
    if sel.n_feasible == 0 and not sampled:
        parts = ", ".join(f"{k} removes {v} of {sel.n_stored}" for k, v in sel.removed.items())
        raise QueryError("no_feasible_grasp", f"no stored grasp of {lib.hand}/{lib.object} "
                         f"satisfies the constraints: {parts}; together they leave none",
                         removed=sel.removed, n_stored=sel.n_stored)
    head = json.dumps({"schema": REPLY_SCHEMA, "hand": lib.hand, "object": lib.object,
                       "frame": source["frame"], "object_pose": source,
                       "n_stored": sel.n_stored, "n_feasible": sel.n_feasible,
                       "removed": sel.removed, "ranking": sel.ranking,
                       **({} if sampling is None else {"sampling": sampling})})
    stored = grasp_json(lib, sel, pose)
    if sampling is not None:  # one ranking by palm distance over both kinds
        stored = merge([(float(sel.distance[i]), g) for i, g in zip(sel.rows, stored)],
                       sampled, query.n)
    return head, ", ".join(stored)
