"""Grasp libraries: one self-contained HDF5 file per (hand, object); see databases/README.md."""

from graspdb.databases.groups import ClusterTable
from graspdb.databases.library import GraspLibrary
from graspdb.databases.rows import GraspTable, TrialTable
from graspdb.databases.schema import SCHEMA, LibraryError

__all__ = ["SCHEMA", "ClusterTable", "GraspLibrary", "GraspTable", "LibraryError", "TrialTable"]
