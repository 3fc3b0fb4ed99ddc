"""Controllers: the shared protocol, on-line MPC (Theorem 1), off-line MPC (Algorithm 1)."""
from .base import Controller, StaticFeedback
from .online import FirstSolveError, InfeasibleStartError, OnlineMPC

__all__ = ["Controller", "StaticFeedback", "OnlineMPC", "InfeasibleStartError", "FirstSolveError"]

try:  # the off-line table is another module of this package (it may not exist yet)
    from .offline import OfflineBuildError, OfflineMPC, OutsideTableError, TableNotFoundError  # noqa: F401
    __all__ += ["OfflineMPC", "OfflineBuildError", "OutsideTableError", "TableNotFoundError"]
except ModuleNotFoundError as exc:  # pragma: no cover
    if exc.name != f"{__name__}.offline":
        raise
