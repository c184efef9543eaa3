"""End to end on a real object: a GP fitted to the YCB mustard bottle, grasps verified
against the mesh itself."""

import numpy as np

from graspdb.builder.program import ProgramOptions, TrialParams
from graspdb.builder.starts import paper_starts
from graspdb.builder.synth import run_trial
from graspdb.hands import load_hand
from graspdb.objects.gp_fit import fit_gp_surface
from graspdb.objects.loading import load_object_file
from graspdb.objects.mesh_truth import MeshTruth


def test_barrett_grasps_the_gp_mustard_bottle_verified_against_its_mesh(shared_data):
    obj = load_object_file(shared_data / "objects/ycb/006_mustard_bottle/decimated_3k.ply")
    gp = fit_gp_surface(obj.points)
    truth = MeshTruth(obj.mesh)
    hand = load_hand("barrett")
    trial = TrialParams(0.5, 0.22 * 3 * hand.max_contact_force)
    starts = paper_starts(gp.bounding_radius, palm_normal=hand.palm_normal, n=12)
    options = ProgramOptions(compile=False)  # a 270-point GP compiles slowly; the VM is fine
    verified = None
    # the first start that verifies (which one does differs between CPUs); ~60 % of this
    # bottle's starts verify, so none of 12 is a regression
    for start in starts:
        g = run_trial(hand, gp, trial, start, options, truth=truth)
        if g.verified:
            verified = g
            break
    assert verified is not None, "no verified grasp in 12 starts"
    v = verified.verdict
    assert max(map(abs, v.truth_contact_distance)) < 3e-3
    assert v.truth_min_clearance > -1e-3 and v.epsilon > 0
    # the check is real: the same grasp against the mesh grown by 15 % is rejected
    moved = MeshTruth(obj.mesh.copy().apply_scale(1.15))
    again = run_trial(hand, gp, trial, verified.start, options, truth=moved)
    assert not again.verified and "truth_contact_distance" in again.verdict.failed
    assert np.isfinite(v.truth_min_clearance)
