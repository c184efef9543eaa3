"""FRoGGeR's half of bench/frogger_compare.py: run in an environment with FRoGGeR installed
(github.com/alberthli/frogger with Drake from PyPI; not a graspdb dependency), never imported
by graspdb.

    <frogger python> bench/frogger_side.py MESH NAME OUT.npz [--grasps 10] [--mu 0.5]
                     [--seed 0]

Generates ``--grasps`` grasps of FRoGGeR's floating Allegro (its own SDF model, 4 fingertips)
on one mesh, as its README's example does (its heuristic initial configurations, its
tolerances; each ``generate_grasp`` resamples until FRoGGeR's own feasibility test passes).
No time limit here: FRoGGeR's ``timeout`` leaves the timed-out search running in its thread,
which would spend CPU nobody counts, so the caller ends this process instead. After every
grasp it rewrites OUT.npz: the CPU time of each (time.process_time, so any threads count)
and what an independent check needs, in the mesh file's frame: the fingertip contact points, and the
vertices of every link's visual mesh (the Allegro's real link shapes, not FRoGGeR's collision
boxes and spheres) posed by Drake's kinematics, with the link's name and whether FRoGGeR lets
it touch the object (its "FROGGERCOL" fingertip geometries). Nothing is checked here.

Its environment, as made on this machine (2026-12-25; Python 3.11): FRoGGeR at f91157f
without its data folder; ``python -m venv ENV``; ``ENV/bin/pip install torch==2.13.0`` (the
CPU build on disk), ``drake==1.51.1``, then numba, dill, jax[cpu], matplotlib, nlopt,
scipy, trimesh, scikit-image, quantecon, qpth, tbb, vhacdx, pyvhacd, open3d one by one
(FRoGGeR's own requirements, resolved together, reach back to a numba that refuses Python
3.11), ``numpy>=2`` again after qpth pulls 1.26 (jax and nlopt need 2), and
``pip install --no-deps -e FROGGER``; open3d needs Debian's libusb-1.0-0.
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import numpy as np


@functools.lru_cache(maxsize=None)
def _vertices(path: str) -> np.ndarray:
    """A visual mesh file's vertices (V, 3), read once (every grasp poses the same files)."""
    import trimesh

    return np.asarray(trimesh.load(path, force="mesh", process=False).vertices)


def posed_visuals(model):
    """(vertices (V, 3) world, link index (V,), link names, touching flags) of every visual
    mesh of the hand at the model's current configuration."""
    from pydrake.geometry import Mesh

    plant, inspector = model.plant, model.scene_graph.model_inspector()
    ctx = model.plant_context
    verts, index, names, touching = [], [], [], []
    for body_index in plant.GetBodyIndices(model.robot_instance):
        body = plant.get_body(body_index)
        X_WB = plant.EvalBodyPoseInWorld(ctx, body).GetAsMatrix4()
        tips = any("FROGGERCOL" in inspector.GetName(g)
                   for g in plant.GetCollisionGeometriesForBody(body))
        for gid in plant.GetVisualGeometriesForBody(body):
            shape = inspector.GetShape(gid)
            if not isinstance(shape, Mesh):
                continue
            path = shape.filename() if hasattr(shape, "filename") else shape.source().path()
            scale = np.asarray(shape.scale3() if hasattr(shape, "scale3") else shape.scale())
            v = _vertices(str(path)) * scale
            X_BG = inspector.GetPoseInFrame(gid).GetAsMatrix4()
            X = X_WB @ X_BG
            verts.append(v @ X[:3, :3].T + X[:3, 3])
            index.append(np.full(len(v), len(names)))
            names.append(body.name())
            touching.append(tips)
    return np.vstack(verts), np.concatenate(index), names, touching


def _mesh_class():
    import trimesh

    class Mesh(trimesh.Trimesh):
        """trimesh's mesh with the ``as_open3d`` FRoGGeR's MeshObject reads (gone from
        trimesh 4.12 and 5, which FRoGGeR's requirements admit)."""

        @property
        def as_open3d(self):
            import open3d as o3d

            return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(self.vertices),
                                             o3d.utility.Vector3iVector(self.faces))

    return Mesh


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mesh")
    ap.add_argument("name")
    ap.add_argument("out")
    ap.add_argument("--grasps", type=int, default=10)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    import trimesh
    from pydrake.math import RigidTransform, RotationMatrix

    from frogger.objects import MeshObjectConfig
    from frogger.robots.robots import AlgrModelConfig
    from frogger.sampling import HeuristicAlgrICSampler
    from frogger.solvers import FroggerConfig

    np.random.seed(a.seed)
    _Mesh = _mesh_class()
    t_setup = time.process_time()
    loaded = trimesh.load(a.mesh, force="mesh")
    mesh = _Mesh(loaded.vertices, loaded.faces, process=False)
    # the object on the ground, as FRoGGeR's example places it: world = file + (0, 0, -z_min)
    X_WO = RigidTransform(RotationMatrix(), np.array([0.0, 0.0, -mesh.bounds[0, 2]]))
    obj = MeshObjectConfig(X_WO=X_WO, mesh=mesh, name=a.name, clean=False).create()
    model = AlgrModelConfig(obj=obj, ns=4, mu=a.mu, d_min=0.001, d_pen=0.005,
                            l_bar_cutoff=0.3, hand="rh", viz=False).create()  # no Meshcat server
    frogger = FroggerConfig(model=model, sampler=HeuristicAlgrICSampler(model),
                            tol_surf=1e-3, tol_joint=1e-2, tol_col=1e-3, tol_fclosure=1e-5,
                            xtol_rel=1e-6, xtol_abs=1e-6, maxeval=1000).create()
    # one grasp first, untimed: numba's and JAX's first compiles are not a grasp's cost
    frogger.generate_grasp()
    setup_s = time.process_time() - t_setup
    X_OW = np.linalg.inv(X_WO.GetAsMatrix4())
    cpu, q_all, tips, verts, vlink = [], [], [], [], []
    names = touching = None
    for _ in range(a.grasps):
        c0 = time.process_time()
        q = frogger.generate_grasp()
        cpu.append(time.process_time() - c0)
        p_W = np.asarray(model.compute_p_tips(q))  # (4, 3) world
        model.set_q(q)
        v_W, index, names, touching = posed_visuals(model)
        q_all.append(q)
        tips.append(p_W @ X_OW[:3, :3].T + X_OW[:3, 3])
        verts.append(v_W @ X_OW[:3, :3].T + X_OW[:3, 3])
        vlink.append(index)
        tmp = a.out + ".tmp.npz"  # whole or not at all: the caller may end this process
        np.savez_compressed(tmp, cpu_s=np.array(cpu), setup_cpu_s=setup_s, q=np.array(q_all),
                            tips_O=np.array(tips), vertices_O=np.array(verts),
                            vertex_link=np.array(vlink), link_names=np.array(names),
                            link_touching=np.array(touching, bool), mu=a.mu,
                            ended_cpu_s=time.process_time())
        os.replace(tmp, a.out)
        print(f"{a.name}: grasp {len(cpu)} in {cpu[-1]:.2f} s CPU", flush=True)

if __name__ == "__main__":
    main()
