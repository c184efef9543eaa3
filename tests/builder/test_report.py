"""`graspdb report`: real libraries (solver results) into real images and a parsable page."""

import json
import time
from collections import Counter
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from graspdb.builder.grasp_render import hand_geometry, radial_mesh, superquadric_mesh
from graspdb.builder.program import ProgramOptions, TrialParams
from graspdb.builder.report import ReportError, write_report, write_reports
from graspdb.builder.starts import paper_starts
from graspdb.builder.synth import run_trial
from graspdb.databases import GraspLibrary
from graspdb.cli import main
from graspdb.hands import load_hand
from graspdb.objects.gp import fibonacci_sphere
from graspdb.objects.gp_fit import GPFitOptions, fit_gp_surface
from graspdb.objects.registry import load_object

SPEC = {"hand": "barrett", "object": "cylinder", "mu": [0.3, 0.7], "note": "<b>&amp</b>"}
IMAGES = {"gallery.png", "yield_vs_mu.png", "quality.png", "solve_times.png"}


class Page(HTMLParser):
    """Everything a test looks at in a page: images, links, text, key-value rows, tables."""

    def __init__(self, text: str):
        super().__init__()
        self.images, self.links, self.text, self.kv, self.tables = [], [], [], {}, []
        self._stack, self._row, self._cell = [], None, None
        self.feed(text)
        self.close()
        assert not [t for t in self._stack if t in ("table", "tr", "details")], self._stack

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a["src"])
            return
        if tag == "a":
            self.links.append(a["href"])
        if tag == "table":
            self.tables.append((a.get("class", ""), []))
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []
        if tag not in ("meta", "br"):
            self._stack.append(tag)

    def handle_endtag(self, tag):
        assert self._stack and self._stack[-1] == tag, (tag, self._stack[-3:])
        self._stack.pop()
        if tag in ("td", "th"):
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr":
            self.tables[-1][1].append(self._row)
            if self.tables[-1][0] == "kv":
                self.kv[self._row[0]] = self._row[1]

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)


def check_png(path: Path) -> None:
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] >= 150 and img.shape[1] >= 250, img.shape
    rgb = img[..., :3].reshape(-1, 3)
    assert np.ptp(rgb) > 0.3 and len(np.unique(rgb[::7], axis=0)) > 20, path  # not one colour


@pytest.fixture(scope="module")
def barrett_trials():
    """Barrett on the cylinder: 6 starts at μ 0.3 and 0.7 (ratio 0.22), real solves."""
    hand, obj = load_hand("barrett"), load_object("cylinder")
    starts = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal, n=12)[:6]
    trials = [TrialParams(mu, hand.weight_for_ratio(0.22)) for mu in (0.3, 0.7)]
    grasps = [run_trial(hand, obj, t, s) for t in trials for s in starts]
    # three clusters need three grasps: μ 0.7 alone verifies ~97 % of its starts (README),
    # so fewer than 3 of 12 is a regression, whatever this CPU's rounding
    n = sum(g.verified for g in grasps)
    assert n >= 3, f"only {n} of 12 Barrett cylinder trials verified"
    return hand, obj, grasps


def make_library(path: Path, barrett_trials, clusters: bool) -> Path:
    hand, obj, grasps = barrett_trials
    with GraspLibrary.create(path, hand, obj, SPEC, {"hand": "a" * 64}, fsync=False) as lib:
        for i, g in enumerate(grasps):
            lib.append_trial(g.to_record(), f"mu={g.trial.mu}|start={g.start.index}|{i}")
        if clusters:
            G = lib.grasps()
            labels = np.arange(len(G)) % 3  # three clusters, representatives 0, 1, 2
            sizes = np.bincount(labels, minlength=3)
            mean = np.array([G.torque_objective[labels == k].mean() for k in range(3)])
            lib.write_clusters(labels, [0, 1, 2], {
                "size": sizes, "mean_torque_objective": mean,
                "normalised_quality": mean.min() / mean, "label": np.array(["a", "b", "c"])},
                {"method": "test"}, {"mean_torque_objective": "N·m"})
        lib.finalise()
    return path


@pytest.fixture(scope="module")
def clustered(tmp_path_factory, barrett_trials) -> Path:
    return make_library(tmp_path_factory.mktemp("lib") / "barrett_cylinder.h5", barrett_trials,
                        True)


def test_report_of_a_clustered_library(tmp_path, clustered, barrett_trials):
    _, _, grasps = barrett_trials
    n, v = len(grasps), sum(g.verified for g in grasps)
    t0 = time.perf_counter()
    r = write_report(clustered, tmp_path / "report")
    assert time.perf_counter() - t0 < 30
    out = tmp_path / "report"
    assert {p.name for p in r.files} == IMAGES | {"index.html"}
    assert (r.n_trials, r.n_grasps, r.n_clusters, r.gallery_panels) == (n, v, 3, 3)
    assert (r.hand, r.object) == ("barrett", "cylinder")
    for name in IMAGES:
        check_png(out / name)
    raw = (out / "index.html").read_text(encoding="utf-8")
    page = Page(raw)
    pngs = {p.name for p in out.glob("*.png")}
    assert set(page.images) == pngs == IMAGES  # relative paths, every image that exists
    assert page.kv["hand"] == "barrett" and page.kv["object"] == "cylinder (superquadric)"
    assert page.kv["trials"] == str(n) and page.kv["verified grasps"] == str(v)
    assert page.kv["verified"] == f"{100 * v / n:.1f} %"
    assert page.kv["schema"] == "graspdb.library/1" and page.kv["clusters"] == "3"
    assert "<b>&amp</b>" not in raw and "&lt;b&gt;&amp;amp&lt;/b&gt;" in raw  # escaped spec
    text = " ".join(page.text)
    assert "no /clusters" not in text
    cells = next(rows for _, rows in page.tables if rows[0] == ["μ", "weight (N)", "trials",
                                                                "verified"])
    assert [(float(m), int(t), int(w)) for m, _, t, w in cells[1:]] == [
        (mu, 6, sum(g.verified for g in grasps if g.trial.mu == mu)) for mu in (0.3, 0.7)]
    quality = next(rows for cls, rows in page.tables if cls == "quality")
    head = quality[0]
    assert head[:2] == ["cluster", "representative"]
    assert {"size", "mean_torque_objective (N·m)", "normalised_quality", "label"} <= set(head)
    assert [row[0] for row in quality[1:]] == ["0", "1", "2"]
    sizes = [row[head.index("size")] for row in quality[1:]]
    assert sum(map(int, sizes)) == v
    failed = Counter(c for g in grasps for c in g.verdict.failed)
    checks = [rows for _, rows in page.tables if rows and rows[0] == ["check", "trials"]]
    if failed:
        assert {k: int(x) for k, x in checks[0][1:]} == dict(failed)
    else:
        assert not checks and "No trial failed a check." in text


def test_library_without_clusters_reports_the_best_grasps_and_says_so(tmp_path, barrett_trials):
    path = make_library(tmp_path / "plain.h5", barrett_trials, False)
    out = tmp_path / "out"
    (out).mkdir()
    (out / "quality.png").write_bytes(b"stale")  # an earlier report's: must not linger
    r = write_report(path, out)
    v = sum(g.verified for g in barrett_trials[2])
    assert r.n_clusters is None and r.gallery_panels == min(6, v)
    assert not (out / "quality.png").exists()
    page = Page((out / "index.html").read_text(encoding="utf-8"))
    assert set(page.images) == {p.name for p in out.glob("*.png")} == IMAGES - {"quality.png"}
    text = " ".join(page.text)
    assert "has no /clusters" in text and "lowest torque objective" in text
    for name in set(page.images):
        check_png(out / name)


def test_a_trial_stopped_by_the_stall_rule_is_explained_under_the_ipopt_status(tmp_path,
                                                                              barrett_trials):
    import dataclasses

    hand, obj, grasps = barrett_trials
    plain = make_library(tmp_path / "plain.h5", barrett_trials, False)
    stopped = list(grasps)  # one trial's solve as the stall rule leaves it
    stopped[0] = dataclasses.replace(grasps[0], solution=dataclasses.replace(
        grasps[0].solution, status="User_Requested_Stop", stopped="stalled: (test)"))
    path = make_library(tmp_path / "stopped.h5", (hand, obj, stopped), False)
    texts = {}
    for name, lib in (("plain", plain), ("stopped", path)):
        out = tmp_path / name
        out.mkdir()
        write_report(lib, out)
        texts[name] = " ".join(Page((out / "index.html").read_text(encoding="utf-8")).text)
    assert "stopped by the stall rule" in texts["stopped"]
    assert "stopped by the stall rule" not in texts["plain"]


def test_gp_object_library_renders(tmp_path):
    gp = fit_gp_surface(fibonacci_sphere(600) * 0.04,
                        GPFitOptions(max_surface_points=60, lbfgs_iterations=10))
    tris = radial_mesh(gp)
    assert len(tris) > 500 and np.abs(gp.g(tris.reshape(-1, 3))).max() < 1e-4
    hand = load_hand("barrett")
    trial = TrialParams(0.5, hand.weight_for_ratio(0.22))
    starts = paper_starts(gp.bounding_radius, palm_normal=hand.palm_normal, n=12)[:6]
    path = tmp_path / "gp.h5"
    n = 0
    with GraspLibrary.create(path, hand, gp, {}, {}, fsync=False) as lib:
        # trials until one verifies (which start does so differs between CPUs), so the
        # gallery has a grasp to draw and the failed trials are in the library too
        for s in starts:
            g = run_trial(hand, gp, trial, s, ProgramOptions(compile=False))
            lib.append_trial(g.to_record(), f"start={s.index}")
            n += 1
            if g.verified:
                break
        lib.finalise()
    r = write_report(path, tmp_path / "out")
    assert r.n_trials == n and r.n_grasps == 1 and r.object == "gp"
    for p in r.files:
        if p.suffix == ".png":
            check_png(p)
    page = Page(r.index_html.read_text(encoding="utf-8"))
    assert page.kv["object"] == "gp (gp)" and page.kv["trials"] == str(n)


def test_surface_and_hand_geometry():
    cyl = load_object("cylinder")
    tris = superquadric_mesh(cyl)
    assert np.abs(cyl.g(tris.reshape(-1, 3))).max() < 1e-6
    hand = load_hand("barrett")
    geo = hand_geometry(hand, hand.theta(hand.mid_q()), [0.0, 0.0, 0.1], [0, 0, 0, 1])
    assert len(geo.segments) >= len(hand.joints) and len(geo.sphere_centres) == len(hand.spheres)
    assert np.allclose(geo.palm, [0.0, 0.0, 0.1]) and len(geo.palm_polygon) >= 3


def test_cli_reports_several_libraries_into_subfolders(tmp_path, clustered, barrett_trials,
                                                       capsys):
    other = make_library(tmp_path / "barrett_cylinder_plain.h5", barrett_trials, False)
    out = tmp_path / "all"
    assert main(["report", str(clustered), str(other), "--out", str(out)]) == 0
    assert str(out / "index.html") in capsys.readouterr().out
    page = Page((out / "index.html").read_text(encoding="utf-8"))
    assert page.links == ["barrett_cylinder/index.html", "barrett_cylinder_plain/index.html"]
    for link in page.links:
        assert (out / link).is_file() and (out / link).parent.joinpath("gallery.png").is_file()


def test_missing_or_corrupt_library_is_a_clear_error(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["report", str(tmp_path / "nope.h5"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "nope.h5: no such grasp library file" in err and "Traceback" not in err
    junk = tmp_path / "junk.h5"
    junk.write_text("not a library")
    assert main(["report", str(junk), "--out", str(out)]) == 2
    assert "not an HDF5 file" in capsys.readouterr().err
    assert not out.exists()  # nothing written for a library that cannot be read
    (tmp_path / "file").write_text("")
    with pytest.raises(ReportError, match="is a file"):
        write_reports([junk], tmp_path / "file")


def physics_group(n: int) -> dict:
    """A /physics as `graspdb validate` writes it, with hold results known by construction:
    even rows hold everywhere but row 0 lets go along +x; odd rows fall in the designed
    direction (moving 10·(i+1) mm)."""
    held = np.ones((n, 7), bool)
    held[1::2, 0] = False
    held[0, 1] = False
    disp = np.zeros((n, 7))
    disp[~held] = 0.05
    disp[1::2, 0] = 0.01 * (np.arange(1, n, 2) + 1)
    return {"held": held, "displacement_m": disp, "rotation_rad": np.where(held, 0.0, 0.5),
            "initial_penetration_m": np.linspace(0.0, 0.003, n)}


def test_report_shows_hold_rates_and_the_grasps_that_let_go(tmp_path, barrett_trials):
    path = make_library(tmp_path / "phys.h5", barrett_trials, False)
    out = tmp_path / "before"
    write_report(path, out)
    assert "has no /physics" in " ".join(Page((out / "index.html").read_text("utf-8")).text)
    with GraspLibrary.open(path, "a") as lib:
        n = lib.n_grasps
        G = lib.grasps()
        directions = ["designed", "+x", "-x", "+y", "-y", "+z", "-z"]
        setup = {"object_pieces": 128, "object_pieces_excess_m": {"max": 0.0028, "p99": 0.0012}}
        lib.write_group("physics", physics_group(n), {"directions": directions, "n_grasps": n,
                                                      "setup_json": json.dumps(setup)})
    r = write_report(path, tmp_path / "after")
    page = Page((tmp_path / "after" / "index.html").read_text("utf-8"))
    held = physics_group(n)["held"]
    assert r.hold_rate_designed == pytest.approx(held[:, 0].mean())
    assert page.kv["grasps simulated"] == str(n)
    assert page.kv["object pieces"] == ("128 convex, their surface up to 2.8 mm outside the "
                                        "mesh (p99 1.2 mm)")
    assert page.kv["held, designed direction"] == f"{100 * held[:, 0].mean():.0f} %"
    assert page.kv["held, all six axis directions"] == f"{100 * held[:, 1:].all(1).mean():.0f} %"
    assert page.kv["initial penetration > 2 mm"] == \
        f"{100 * np.mean(np.linspace(0, 0.003, n) > 0.002):.0f} %"
    cells = next(rows for _, rows in page.tables if rows[0][:3] == ["μ", "weight (N)", "grasps"])
    for mu, w, k, designed, six in cells[1:]:
        sel = (G.mu == float(mu)) & (G.weight == pytest.approx(float(w), rel=1e-3))
        assert int(k) == sel.sum() and designed == f"{100 * held[sel, 0].mean():.0f} %"
    assert sum(int(row[2]) for row in cells[1:]) == n
    # the failure table: designed-direction failures first, the one that moved most on top
    fails = next(rows for _, rows in page.tables if rows[0][:2] == ["grasp", "μ"]
                 and "let go along" in rows[0])
    assert n <= 12  # 12 trials: every failing row fits the table's 10
    assert [int(row[0]) for row in fails[1:]] == list(range(1, n, 2))[::-1] + [0]
    assert fails[-1][3] == "+x" and fails[1][3] == "designed"
    assert "physics_failures.png" in page.images
    check_png(tmp_path / "after" / "physics_failures.png")
    # grasps appended since: /physics is stale, and the page says so instead of showing it
    with GraspLibrary.open(path, "a") as lib:
        lib.append_trial(next(g for g in barrett_trials[2] if g.verified).to_record(), "again")
    write_report(path, tmp_path / "after")
    page = Page((tmp_path / "after" / "index.html").read_text("utf-8"))
    assert "stale" in " ".join(page.text) and "physics_failures.png" not in page.images
    assert not (tmp_path / "after" / "physics_failures.png").exists()


def test_a_trial_not_attempted_and_a_refused_cell_are_reported(tmp_path, barrett_trials):
    from graspdb.builder.synth import not_attempted, program_of

    hand, obj, grasps = barrett_trials
    g = grasps[0]
    prog = program_of(hand, obj, ProgramOptions())
    x0 = prog.initial_guess(g.start.position, g.start.quaternion)
    skipped = not_attempted(hand, g.start, g.trial, x0, prog, "not solved: (test)")
    path = tmp_path / "skips.h5"
    refused = {"mu": 0.5, "weight_N": 99.0, "bound_N": 20.0, "reason": "no grasp holds 99 N"}
    with GraspLibrary.create(path, hand, obj, {**SPEC, "refused_cells": [refused]},
                             {"hand": "a" * 64}, fsync=False) as lib:
        for i, t in enumerate(list(grasps) + [skipped]):
            lib.append_trial(t.to_record(), f"k{i}")
        lib.finalise()
    out = tmp_path / "out"
    out.mkdir()
    write_report(path, out)
    page = Page((out / "index.html").read_text(encoding="utf-8"))
    assert "not solved: no grasp holds 99 N" in " ".join(page.text)
    assert page.kv["not attempted (skip_dominated)"] == "1"
    assert page.kv["trials"] == str(len(grasps) + 1)
    solved = np.median([t.solution.solve_time for t in grasps]) * 1e3
    assert page.kv["median solve time"] == f"{solved:.1f} ms"
