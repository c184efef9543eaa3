"""Physics validation of stored grasps in MuJoCo (issue 13, item 4).

``scene`` builds the MjSpec scene (the hand from its own description file, palm fixed at
the grasp's pose; the object free, its convex pieces from ``object_mesh``), ``control`` the
finger controller (paper eq. 17, or a squeeze), ``hold`` the hold test of one grasp,
``validate`` a whole library (results in its /physics group). ``sources`` finds the files.
"""

from graspdb.builder.physics.hold import DIRECTIONS, GraspState, HoldResult, HoldSettings, hold_test
from graspdb.builder.physics.sources import NotSimulableError, PhysicsError
from graspdb.builder.physics.validate import LibraryValidation, read_validation, validate_library

__all__ = ["DIRECTIONS", "GraspState", "HoldResult", "HoldSettings", "LibraryValidation",
           "NotSimulableError", "PhysicsError", "hold_test", "read_validation",
           "validate_library"]
