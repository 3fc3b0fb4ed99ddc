"""Conventional controllers to compare the robust sampled-data MPC against."""
from .nominal import QP_SOLVER_PREFERENCE, NominalMPC

__all__ = ["NominalMPC", "QP_SOLVER_PREFERENCE"]
