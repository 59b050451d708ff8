"""Kinematic models: DH tables and their independent forward kinematics."""

from planner.kinematics.dh import DHTable, dh_fk, dh_matrix

__all__ = ["DHTable", "dh_fk", "dh_matrix"]
