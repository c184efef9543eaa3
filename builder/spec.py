"""The build spec of ``graspdb build``: which libraries to build, and how (YAML or TOML).

    name: nightly                        # optional (default: the file's stem)
    output: graspdb-build                # folder of the libraries, relative to the spec file
    hands:                               # built-in names, or a description file + sidecar
      - barrett
      - {builtin: icub, all_loads: true}   # this hand's margins.all_loads
      - {builtin: barrett, friction_margin: 0.3}   # this hand's margins.friction
      - {builtin: barrett, retry_cold: false}      # this hand's solver.retry_cold
      - {builtin: barrett, skip_dominated: true}   # ... and solver.skip_dominated
      - {file: ../shared/data/hands/wonik_allegro_mjcf/right_hand.xml,
         sidecar: hands/sidecars/allegro_right.yaml, name: allegro}
    objects:
      - {builtin: cylinder}              # or just: cylinder
      - {superquadric: [0.03, 0.045, 0.06, 0.2, 0.2], name: box}
      - {file: mug.ply, scale: 1.0, viewpoint: [0, 0, 1]}   # a GP fitted at build time
      - {file: can.ply, surface: gp}     # the GP in the program (default for a mesh: grid)
      - {model: mustard.json}            # a model saved by `graspdb object fit`
      - {file: can.ply, mass: 0.349}     # its real mass (kg): its one weight, m·g, in place
                                         # of the spec's weights or weight_ratios
    mu: [0.1, 0.3, 0.5, 0.7, 0.9]        # default: the paper's
    weight_ratios: [0.22, 0.44, 0.66]    # or weights: [9.9, 19.8] (N); default: the paper's
    starts: {scheme: paper, count: 126, standoff: 0.06}   # scheme: paper or facing
    solver: {max_iter: 600, continuation: true, retry_cold: true, compile: auto, hessian: auto,
             skip_dominated: false,       # true: a start skips the cells harder than one it
                                          # failed (recorded as not_attempted)
             presolve_smoothing: 1.0,     # grids: a first solve on the grid smoothed (nodes)
             presolve_unloaded: false,    # true: weight-0 cells take it too (more grasps per
                                          # start, fewer per CPU s: README, FRoGGeR's task)
             presolve_max_iter: null,     # that first solve's own cap (null: max_iter)
             lbfgs_system: extended,      # or sherman-morrison: how IPOPT solves its steps
                                          # with the limited-memory Hessian (grids, GPs)
             stall: auto}                 # or {after: 200, violation: 0.01}: stop a solve
                      # never that close to feasible by then (a list of them: checkpoints);
                      # auto: the surface kind's (grids: 200, 0.01); null: never
    margins: {friction: 0.1, epsilon_min: 0.002, min_normal_force_ratio: 0.3,
              link_clearance: 0.001, all_loads: false}   # no link clearance for the iCub;
                      # friction unnamed: each hand's sidecar `friction_margin`, else 0.1
    validate: false                      # true: every library's grasps held in MuJoCo too

Every path in a spec is relative to the spec file's folder (a nightly job's working
directory is arbitrary); the built-in default spec's output is relative to the current
directory. Loading validates everything that can be checked without solving; a SpecError
names the field (``objects[1].scale``) and what is valid.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path

import yaml

from graspdb.builder.margins import Margins
from graspdb.builder.iterate_watch import Stall
from graspdb.builder.program import HESSIANS, LBFGS_SYSTEMS, ProgramOptions
from graspdb.builder.spec_reader import SpecError, FieldReader
from graspdb.errors import InvalidValueError
from graspdb.hands.registry import BUILTIN_HANDS
from graspdb.hands.sidecar import MAX_FRICTION_MARGIN
from graspdb.objects.registry import BUILTIN_OBJECTS
from graspdb.objects.sdf_fit import FILE_SURFACES as SURFACES
from graspdb.objects.superquadric import Superquadric

SCHEMA = "graspdb.build-spec/1"
STANDARD_GRAVITY = 9.80665  # m/s², for an object's mass
PAPER_MU = (0.1, 0.3, 0.5, 0.7, 0.9)  # §8.1, bench/cylinder_experiment.py
PAPER_RATIOS = (0.22, 0.44, 0.66)  # weight / (fingers × max fingertip force)
SCHEMES = ("paper", "facing")
N_PAPER_STARTS = 126  # 42 orientations × 3 positions
DEFAULT_SPEC = Path(__file__).with_name("default_spec.yaml")
# a hand entry's own settings, over the spec's (builder/jobs.py)
_ENTRY_KEYS = ("all_loads", "friction_margin", "retry_cold", "skip_dominated")
_MARGIN_KEYS = ("friction", "epsilon_min", "min_normal_force_ratio", "link_clearance",
                "all_loads")


@dataclass(frozen=True)
class HandEntry:
    label: str  # used in the library's file name
    builtin: str | None = None
    file: Path | None = None  # URDF / MJCF
    sidecar: Path | None = None
    all_loads: bool | None = None  # this hand's margins.all_loads; None: the spec's
    # this hand's margins.friction; None: the spec's margins.friction where it names one,
    # else the hand's sidecar ``friction_margin``, else Margins' default (builder/jobs.py)
    friction_margin: float | None = None
    retry_cold: bool | None = None  # this hand's solver.retry_cold; None: the spec's
    skip_dominated: bool | None = None  # this hand's solver.skip_dominated; None: the spec's


@dataclass(frozen=True)
class ObjectEntry:
    label: str
    kind: str  # builtin | superquadric | file | model
    builtin: str | None = None
    superquadric: tuple[float, ...] | None = None  # a b c (m) eps1 eps2
    file: Path | None = None  # cloud or mesh: a GP is fitted at build time
    scale: float = 1.0  # file units → m
    viewpoint: tuple[float, float, float] | None = None
    # the program's surface for a file: "grid" (a tricubic signed-distance grid of the
    # mesh, or of the GP for a cloud: objects/sdf_fit.py), "gp" (the GP itself), or "auto"
    # (grid for a mesh, gp for a cloud: README "The grid surrogate" for the measurements)
    surface: str = "auto"
    model: Path | None = None  # a saved model (JSON)
    # kg: the object's own mass. Its library then has one weight, mass × STANDARD_GRAVITY,
    # instead of the spec's weights / weight_ratios: a ratio of the hand's force is the
    # paper's experiment, but a real object weighs what it weighs (the Allegro at ratio
    # 0.22 plans for 8.8 N, 2.6 times the YCB soup can's 3.4 N)
    mass: float | None = None




@dataclass(frozen=True)
class StartSpec:
    scheme: str = "paper"
    count: int = N_PAPER_STARTS
    # m beyond the object's bounding sphere ("paper"), beyond its outermost surface along
    # the palm normal ("facing")
    standoff: float = 0.06


@dataclass(frozen=True)
class SolverSpec:
    """The spec's ``solver:``: the program's own options (IPOPT's iteration cap, the Hessian:
    None = the surface kind's choice, exact for superquadrics, limited-memory for GPs and
    grids) and how a build runs the trials of one start."""

    program: ProgramOptions = ProgramOptions()
    continuation: bool = True  # each start through its cells easiest first (README: best)
    retry_cold: bool = True  # a failed warm solve is retried from the start pose
    # a start skips the cells harder than one it failed (builder/synth.sweep_cells)
    skip_dominated: bool = False
    compile: bool | None = None  # None ("auto"): compiled C for superquadrics and grids


@dataclass(frozen=True)
class BuildSpec:
    name: str
    source: str  # the file it came from (for messages)
    hands: tuple[HandEntry, ...]
    objects: tuple[ObjectEntry, ...]
    mu: tuple[float, ...] = PAPER_MU
    weights: tuple[float, ...] | None = None  # N; exactly one of weights, weight_ratios
    weight_ratios: tuple[float, ...] | None = PAPER_RATIOS
    starts: StartSpec = StartSpec()
    solver: SolverSpec = SolverSpec()
    output: Path = Path("graspdb-build")
    margins: Margins = Margins()
    validate: bool = False  # hold every stored grasp in MuJoCo (builder/physics) when built
    # the margins the spec names (the rest are Margins' defaults): a hand's sidecar
    # ``friction_margin`` applies only where the spec does not name margins.friction
    margins_named: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        """JSON-able, paths as absolute strings."""
        return json.loads(json.dumps(asdict(self), default=str))


def _hand(src: str, i: int, doc, base: Path) -> HandEntry:
    where = f"hands[{i}]"
    if isinstance(doc, str):
        if doc not in BUILTIN_HANDS:
            raise SpecError(src, where, f"unknown hand {doc!r}", "a built-in hand ("
                            f"{', '.join(sorted(BUILTIN_HANDS))}) or {{file: PATH, sidecar: PATH}}")
        return HandEntry(doc, builtin=doc)
    if isinstance(doc, dict) and "builtin" in doc:
        r = FieldReader(src, where, doc, ("builtin", "name") + _ENTRY_KEYS)
        name = doc["builtin"]
        if name not in BUILTIN_HANDS:
            r.fail("builtin", f"{name!r}", f"a built-in hand ({', '.join(sorted(BUILTIN_HANDS))})")
        return HandEntry(r.label("name", doc.get("name", name)), builtin=name,
                         **_entry_settings(r, doc))
    r = FieldReader(src, where, doc, ("file", "sidecar", "name") + _ENTRY_KEYS)
    for k in ("file", "sidecar"):
        if k not in doc:
            r.fail(k, "missing", "a hand from files needs both file (URDF/MJCF) and sidecar "
                   "(YAML, see docs/adding-a-hand.md)")
    f = r.path("file", doc["file"], base, "URDF or MJCF file")
    sc = r.path("sidecar", doc["sidecar"], base, "grasp sidecar (YAML)")
    return HandEntry(r.label("name", doc.get("name", sc.stem)), file=f, sidecar=sc,
                     **_entry_settings(r, doc))


def _entry_settings(r: FieldReader, doc: dict) -> dict:
    """A hand entry's own all_loads, friction_margin, retry_cold and skip_dominated (None
    where it gives none)."""
    out = {k: None if k not in doc else r.boolean(k, doc[k])
           for k in ("all_loads", "retry_cold", "skip_dominated")}
    out["friction_margin"] = None
    if "friction_margin" in doc:
        out["friction_margin"] = r.number("friction_margin", doc["friction_margin"],
                                          f"0 <= friction_margin <= {MAX_FRICTION_MARGIN} "
                                          "(forces within μ(1 − m_μ))",
                                          lambda x: 0 <= x <= MAX_FRICTION_MARGIN)
    return out


def _object(src: str, i: int, doc, base: Path) -> ObjectEntry:
    where = f"objects[{i}]"
    if isinstance(doc, str):
        doc = {"builtin": doc}
    kinds = ("builtin", "superquadric", "file", "model")
    r = FieldReader(src, where, doc, (*kinds, "name", "scale", "viewpoint", "surface", "mass"))
    given = [k for k in kinds if k in doc]
    if len(given) != 1:
        r.fail("", f"{len(given)} of {', '.join(kinds)}", "exactly one of them")
    kind = given[0]
    mass = None if doc.get("mass") is None else r.number(
        "mass", doc["mass"], "the object's mass in kg, > 0 and at most 100", lambda x: 0 < x <= 100)
    if kind != "file":
        for k in ("scale", "viewpoint", "surface"):
            if k in doc:
                r.fail(k, f"given for a {kind} object", "scale, viewpoint and surface only "
                                                        "with file")
    name = doc.get("name")
    if kind == "builtin":
        b = doc["builtin"]
        if b not in BUILTIN_OBJECTS:
            r.fail("builtin", f"unknown object {b!r}", ", ".join(sorted(BUILTIN_OBJECTS)))
        return ObjectEntry(r.label("name", name or b), kind, builtin=b, mass=mass)
    if kind == "superquadric":
        sq = r.numbers("superquadric", doc["superquadric"], "a b c (m, 0.001..2) and eps1 "
                       "eps2 (0.1..1.9, convex)", lambda x: x > 0, n=5)
        try:
            Superquadric(*sq)
        except InvalidValueError as exc:
            r.fail("superquadric", f"{list(sq)!r}: {exc.field} {exc.value!r}", exc.valid)
        return ObjectEntry(r.label("name", name or "superquadric"), kind, superquadric=sq,
                           mass=mass)
    if kind == "model":
        p = r.path("model", doc["model"], base, "object model (JSON from `graspdb object fit`)")
        return ObjectEntry(r.label("name", name or p.stem), kind, model=p, mass=mass)
    p = r.path("file", doc["file"], base, "point cloud or mesh file")
    scale = r.number("scale", doc.get("scale", 1.0), "a factor > 0 from file units to "
                     "metres", lambda x: x > 0)
    vp = doc.get("viewpoint")
    vp = None if vp is None else r.numbers("viewpoint", vp, "finite", lambda x: True, n=3)
    surface = doc.get("surface", "auto")
    if surface not in SURFACES:
        r.fail("surface", repr(surface), " or ".join(map(repr, SURFACES)))
    from graspdb.objects.loading import object_name

    return ObjectEntry(r.label("name", name or object_name(p)), kind, file=p, scale=scale,
                       viewpoint=vp, surface=surface, mass=mass)


def _unique(src: str, what: str, labels: list[str]) -> None:
    seen = {}
    for i, lab in enumerate(labels):
        if lab in seen:
            raise SpecError(src, f"{what}[{i}].name", f"{lab!r} again (as {what}[{seen[lab]}])",
                            "distinct names: give each entry its own `name:`")
        seen[lab] = i


def parse_spec(doc, base: Path, source: str = "<spec>", output_base: Path | None = None,
               default_name: str = "build") -> BuildSpec:
    """A BuildSpec of a parsed document; relative paths start at ``base`` (the output folder
    at ``output_base``, default ``base``)."""
    keys = ("schema", "name", "output", "hands", "objects", "mu", "weights", "weight_ratios",
            "starts", "solver", "margins", "validate")
    r = FieldReader(source, "", doc, keys)
    if doc.get("schema", SCHEMA) != SCHEMA:
        r.fail("schema", f"{doc['schema']!r}", repr(SCHEMA))
    for k in ("hands", "objects"):
        if not isinstance(doc.get(k), list) or not doc[k]:
            r.fail(k, "missing or empty" if not doc.get(k) else f"{doc[k]!r}", "a list of one "
                   "or more " + ("built-in names or {file, sidecar}" if k == "hands" else
                                 "{builtin | superquadric | file | model}"))
    hands = [_hand(source, i, h, base) for i, h in enumerate(doc["hands"])]
    objects = [_object(source, i, o, base) for i, o in enumerate(doc["objects"])]
    _unique(source, "hands", [h.label for h in hands])
    _unique(source, "objects", [o.label for o in objects])
    mu = r.numbers("mu", doc.get("mu", list(PAPER_MU)), "0 < mu <= 5",
                   lambda x: 0 < x <= 5)
    if "weights" in doc and "weight_ratios" in doc:
        r.fail("weights", "given with weight_ratios", "one of weights (N) or weight_ratios")
    weights = ratios = None
    if "weights" in doc:
        weights = r.numbers("weights", doc["weights"], "a weight >= 0 N", lambda x: x >= 0)
    else:
        ratios = r.numbers("weight_ratios", doc.get("weight_ratios", list(PAPER_RATIOS)),
                           "0 < ratio <= 1 (weight / all fingertips' max force)",
                           lambda x: 0 < x <= 1)
    s = FieldReader(source, "starts", doc.get("starts", {}), ("scheme", "count", "standoff"))
    scheme = s.doc.get("scheme", "paper")
    if scheme not in SCHEMES:
        s.fail("scheme", f"{scheme!r}", ", ".join(SCHEMES) + " (the paper's 42 orientations "
               "× 3 positions; those orientations aimed at the object, builder/facing_starts.py)")
    starts = StartSpec(scheme, s.integer("count", s.doc.get("count", N_PAPER_STARTS), 1,
                                         N_PAPER_STARTS),
                       s.number("standoff", s.doc.get("standoff", 0.06), "0 < standoff <= "
                                "0.5 m", lambda x: 0 < x <= 0.5))
    v = FieldReader(source, "solver", doc.get("solver", {}),
                ("max_iter", "continuation", "retry_cold", "skip_dominated", "compile",
                 "hessian", "presolve_smoothing", "presolve_unloaded", "presolve_max_iter",
                 "stall", "lbfgs_system"))
    comp = v.doc.get("compile", "auto")
    if comp != "auto":
        comp = v.boolean("compile", comp)
    hess = v.doc.get("hessian", "auto")
    if hess != "auto" and hess not in HESSIANS:
        v.fail("hessian", f"{hess!r}", ", ".join(("auto",) + HESSIANS))
    lbfgs = v.doc.get("lbfgs_system", ProgramOptions.lbfgs_system)
    if lbfgs not in LBFGS_SYSTEMS:
        v.fail("lbfgs_system", f"{lbfgs!r}", ", ".join(LBFGS_SYSTEMS))
    program = ProgramOptions(
        max_iter=v.integer("max_iter", v.doc.get("max_iter", ProgramOptions.max_iter), 1, 100000),
        hessian=None if hess == "auto" else hess,
        presolve_sigma=v.number("presolve_smoothing", v.doc.get(
            "presolve_smoothing", ProgramOptions.presolve_sigma), "0 ≤ nodes ≤ 4 (0: none)",
            lambda s: 0 <= s <= 4),
        presolve_unloaded=v.boolean("presolve_unloaded", v.doc.get(
            "presolve_unloaded", ProgramOptions.presolve_unloaded)),
        presolve_max_iter=_optional_count(v, "presolve_max_iter",
                                          ProgramOptions.presolve_max_iter),
        stall=_stall(source, v.doc.get("stall", ProgramOptions.stall)), lbfgs_system=lbfgs)
    solver = SolverSpec(program=program,
                        continuation=v.boolean("continuation", v.doc.get("continuation", True)),
                        retry_cold=v.boolean("retry_cold", v.doc.get("retry_cold", True)),
                        skip_dominated=v.boolean("skip_dominated",
                                                 v.doc.get("skip_dominated", False)),
                        compile=None if comp == "auto" else comp)
    g = FieldReader(source, "margins", doc.get("margins", {}), _MARGIN_KEYS)
    d = Margins()
    values = {k: g.number(k, g.doc.get(k, getattr(d, k)), "a finite number")
              for k in ("friction", "epsilon_min", "min_normal_force_ratio", "link_clearance")}
    try:  # the ranges are Margins' own
        margins = Margins(**values, all_loads=g.boolean("all_loads",
                                                        g.doc.get("all_loads", d.all_loads)))
    except InvalidValueError as exc:
        g.fail(exc.field.removeprefix("margin "), f"{exc.value!r}", exc.valid)
    out = Path(r.text("output", doc.get("output", "graspdb-build"), "a folder path"))
    out = out if out.is_absolute() else (output_base or base) / out
    return BuildSpec(r.label("name", doc.get("name", default_name)), source, tuple(hands),
                     tuple(objects), mu, weights, ratios, starts, solver, out.resolve(),
                     margins, r.boolean("validate", doc.get("validate", False)),
                     tuple(sorted(k for k in g.doc if k in _MARGIN_KEYS)))


def _optional_count(r: FieldReader, key: str, default: int | None) -> int | None:
    value = r.doc.get(key, default)
    return None if value is None else r.integer(key, value, 1, 100000)


def _stall(source: str, doc) -> Stall | str | None:
    """``solver.stall``: "auto" (the surface kind's rule), null/false (never stop a solve
    early), {after, violation}, or a list of those (checkpoints: stop at the first one a
    solve misses)."""
    if doc is None or doc is False or doc == "auto":
        return None if doc is False else doc
    valid = '"auto", null or {after: iterations ≥ 1, violation: > 0}, or a list of those'
    if isinstance(doc, list) and doc:
        steps = sorted(_stall_step(source, f"solver.stall[{i}]", d, valid)
                       for i, d in enumerate(doc))
        return Stall(*steps[-1], earlier=tuple(steps[:-1]))
    if not isinstance(doc, dict):
        FieldReader(source, "solver", {}, ()).fail("stall", f"{doc!r}", valid)
    return Stall(*_stall_step(source, "solver.stall", doc, valid))


def _stall_step(source: str, where: str, doc, valid: str) -> tuple[int, float]:
    if not isinstance(doc, dict):
        FieldReader(source, "solver", {}, ()).fail(where[len("solver."):], f"{doc!r}", valid)
    r = FieldReader(source, where, doc, ("after", "violation"))
    for key in ("after", "violation"):
        if key not in doc:
            r.fail(key, "missing", 'after (iterations ≥ 1) and violation (> 0), or "auto" or null')
    return (r.integer("after", doc["after"], 1, 100000),
            r.number("violation", doc["violation"], "a number > 0", lambda x: x > 0))


def load_spec(path) -> BuildSpec:
    """Read and validate a spec file (.yaml, .yml or .toml)."""
    path = Path(path)
    if not path.is_file():
        raise SpecError(str(path), "(file)", "no such spec file", "an existing .yaml, .yml "
                        "or .toml file")
    suffix = path.suffix.lower()
    text = path.read_text()
    try:
        if suffix in (".yaml", ".yml"):
            doc = yaml.safe_load(text)
        elif suffix == ".toml":
            doc = tomllib.loads(text)
        else:
            raise SpecError(str(path), "(file)", f"suffix {path.suffix!r}", ".yaml, .yml, .toml")
    except (yaml.YAMLError, tomllib.TOMLDecodeError) as exc:
        raise SpecError(str(path), "(file)", f"not valid {suffix[1:].upper()} ({exc})",
                        "a YAML or TOML document") from exc
    return parse_spec(doc, path.parent.resolve(), str(path), default_name=path.stem)


def default_spec() -> BuildSpec:
    """The built-in nightly spec (builder/default_spec.yaml); output under the current
    directory."""
    doc = yaml.safe_load(DEFAULT_SPEC.read_text())
    return parse_spec(doc, DEFAULT_SPEC.parent, "(built-in default spec)", Path.cwd())
