"""Physics validation of a whole library: every stored grasp through the hold test, the
results written back into the library as group /physics.

Why a group of its own and not /grasps/sim_* columns: /grasps holds exactly the columns of
databases.schema.GRASP_COLUMNS, which every library must have (check_library refuses a file
missing one) and which every append grows together. Extra sim_* datasets there would not be
grown when a build later appends grasps (a resumed or extended library), so their row counts
would silently disagree with n_grasps; adding them to the schema would invalidate every
library written so far; and write_group, the library's atomic way to add data, refuses the
reserved /grasps. /physics is written with write_group (a copy renamed over the file, like
every change to a library), row i belonging to /grasps row i, and records ``n_grasps``:
``read_validation`` calls a /physics of another grasp count stale.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from graspdb.builder.physics.hold import DIRECTIONS, HoldSettings, GraspState, hold_test
from graspdb.builder.physics.object_mesh import object_geometry
from graspdb.builder.physics.scene import SceneSettings, build_scene
from graspdb.builder.physics.sources import NotSimulableError, PhysicsError, hand_source
from graspdb.databases import GraspLibrary
from graspdb.builder.verify import Verdict

GROUP = "physics"
DEEP = 0.002  # m: initial penetrations deeper than this are counted in the summary


@dataclass(frozen=True, eq=False)
class LibraryValidation:
    """Per-grasp hold results of one library (row i = /grasps row i) and their summary."""

    path: Path
    hand: str
    object: str
    directions: tuple[str, ...]
    held: np.ndarray  # (n, 7) bool
    displacement: np.ndarray  # (n, 7) m
    rotation: np.ndarray  # (n, 7) rad
    initial_penetration: np.ndarray  # (n,) m
    wall_s: np.ndarray  # (n,) s per grasp
    not_simulable: str | None = None  # why the hand cannot be simulated, if it cannot
    setup: dict = dataclasses.field(default_factory=dict)  # hand file, object mesh, settings

    @property
    def n_grasps(self) -> int:
        return len(self.held)

    def summary(self) -> dict:
        n = self.n_grasps
        rate = lambda a: float(np.mean(a)) if n else float("nan")  # noqa: E731
        return {"path": str(self.path), "hand": self.hand, "object": self.object,
                "n_grasps": n, "not_simulable": self.not_simulable,
                "hold_rate_designed": rate(self.held[:, 0]) if n else float("nan"),
                "hold_rate_all6": rate(self.held[:, 1:].all(axis=1)) if n else float("nan"),
                "hold_rate_per_direction": dict(zip(self.directions, (
                    self.held.mean(axis=0) if n else np.full(len(self.directions), np.nan)
                ).tolist())),
                "median_initial_penetration_m": float(np.median(self.initial_penetration))
                if n else float("nan"),
                "share_penetration_over_2mm": rate(self.initial_penetration > DEEP),
                "median_wall_s_per_grasp": float(np.median(self.wall_s)) if n else float("nan"),
                # how much fatter MuJoCo's object is than the true one where pieces bridge
                # a concavity (object_mesh.pieces_excess)
                "object_pieces": self.setup.get("object_pieces"),
                "object_pieces_excess_m": self.setup.get("object_pieces_excess_m")}


def validate_library(path, settings: HoldSettings = HoldSettings(),
                     scene_settings: SceneSettings = SceneSettings(), write: bool = True,
                     progress=None) -> LibraryValidation:
    """Hold-test every grasp of the library at ``path``; with ``write``, store /physics.
    A hand without a matching description file gives a result with ``not_simulable`` set
    (and nothing written); a missing file or a bad library raises."""
    path = Path(path)
    with GraspLibrary.open(path) as lib:
        spec, hand, surface = lib.spec(), lib.hand_model(), lib.surface()
        grasps, trials = lib.grasps(), lib.trials()
        names = lib.attrs()
    hand_name, obj_name = str(names["hand"]), str(names["object"])
    n, D = len(grasps), len(DIRECTIONS)
    try:
        source = hand_source(hand.name, spec)
    except NotSimulableError as exc:
        z = np.zeros((n, D))
        return LibraryValidation(path, hand_name, obj_name, DIRECTIONS, z.astype(bool), z, z,
                                 np.zeros(n), np.zeros(n), not_simulable=str(exc))
    geo = object_geometry(spec, surface)
    scene = build_scene(hand, source, geo, scene_settings)
    if tuple(grasps.joint_names) != tuple(hand.joint_names):
        raise PhysicsError(f"{path}: /grasps joints {grasps.joint_names} differ from the "
                           f"hand's {hand.joint_names}")
    F = len(hand.contacts)
    out = {k: np.zeros((n, D)) for k in ("displacement", "rotation")}
    held = np.zeros((n, D), bool)
    vectors = np.zeros((n, D, 3))
    pen, wall = np.zeros(n), np.zeros(n)
    backed, settled, planned = np.zeros((n, F)), np.zeros((n, F)), np.zeros((n, F))
    # each grasp's grip for every load, if it was planned for them (its trial's verdict)
    grips = [Verdict.from_dict(json.loads(trials.verdict_json[int(t)])).all_loads_squeeze
             for t in grasps.trial]
    for i in range(n):
        r = hold_test(scene, GraspState.from_table(grasps, i, trials.gravity[grasps.trial[i]],
                                                   grips[i]), settings)
        held[i], out["displacement"][i], out["rotation"][i] = r.held, r.displacement, r.rotation
        vectors[i], pen[i], wall[i] = r.vectors, r.initial_penetration, r.wall_s
        backed[i], settled[i], planned[i] = (r.backed_off, r.settled_normal_forces,
                                             r.planned_normal_forces)
        if progress is not None:
            progress(i + 1, n)
    setup = {"hand_file": str(source.file), "hand_file_reason": source.reason,
             "object_mesh": geo.source, "object_pieces": len(geo.parts),
             "object_pieces_excess_m": {"max": geo.excess_m[0], "p99": geo.excess_m[1]},
             "hold": _jsonable(dataclasses.asdict(settings)),
             "scene": _jsonable(dataclasses.asdict(scene_settings))}
    result = LibraryValidation(path, hand_name, obj_name, DIRECTIONS, held,
                               out["displacement"], out["rotation"], pen, wall, setup=setup)
    if write:
        s = result.summary()
        arrays = {"held": held, "displacement_m": out["displacement"],
                  "rotation_rad": out["rotation"], "initial_penetration_m": pen,
                  "load_direction": vectors, "backed_off_rad": backed,
                  "settled_normal_force_N": settled, "planned_normal_force_N": planned,
                  "wall_s": wall}
        units = {"held": "", "displacement_m": "m", "rotation_rad": "rad",
                 "initial_penetration_m": "m", "load_direction": "1 (object frame)",
                 "backed_off_rad": "rad", "settled_normal_force_N": "N",
                 "planned_normal_force_N": "N", "wall_s": "s"}
        with GraspLibrary.open(path, "a") as lib:
            lib.write_group(GROUP, arrays, {
                "directions": list(DIRECTIONS), "n_grasps": n, "frame": "object",
                "units_json": json.dumps(units), "setup_json": json.dumps(setup),
                "hold_rate_designed": s["hold_rate_designed"],
                "hold_rate_all6": s["hold_rate_all6"],
                "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                "description": "MuJoCo hold test of each /grasps row (builder/physics): "
                               "held, displacement and rotation per load direction, "
                               "initial penetration of the real hand geometry"})
    return result


def read_validation(path) -> tuple[dict, dict]:
    """(arrays, attributes) of a library's /physics; a PhysicsError if there is none or it
    is stale (written for another number of grasps)."""
    with GraspLibrary.open(path) as lib:
        n = lib.n_grasps
        arrays, attrs = lib.read_group(GROUP)
    if int(attrs.get("n_grasps", -1)) != n:
        raise PhysicsError(f"{path}: /{GROUP} was written for {attrs.get('n_grasps')} grasps, "
                           f"the library has {n}; run `graspdb validate {path}` again")
    return arrays, attrs


def _jsonable(doc):
    if isinstance(doc, dict):
        return {k: _jsonable(v) for k, v in doc.items()}
    if isinstance(doc, (list, tuple)):
        return [_jsonable(v) for v in doc]
    return float(doc) if isinstance(doc, np.floating) else doc
