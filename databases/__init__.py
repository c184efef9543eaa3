"""Grasp libraries: one self-contained HDF5 file per (hand, object); see databases/README.md."""

from databases.groups import ClusterTable
from databases.library import GraspLibrary
from databases.rows import GraspTable, TrialTable
from databases.schema import SCHEMA, LibraryError

__all__ = ["SCHEMA", "ClusterTable", "GraspLibrary", "GraspTable", "LibraryError", "TrialTable"]
