"""Backend comparison: the same Theorem 1 problem solved by several SDP backends, side by side.

Every backend sees the same :class:`~sdmpc.ConicForm` (built once) and every result is judged
by the same numpy certificate, so the columns mean the same thing for every solver. A
backend that is not installed, not licensed or that crashes gets a row with the reason; the
comparison goes on.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field

import numpy as np

from . import backends as _backends
from .formulation import TOL_SCALED_VIOLATION, TOL_VIOLATION, formulate
from .problem import Problem

__all__ = ["compare_backends", "BackendComparison", "ROW_FIELDS"]

#: columns of a comparison row (and of the JSON "backends" list)
ROW_FIELDS = ("backend", "status", "eps", "rel_dev", "max_violation", "scaled_violation", "gap",
              "setup_time", "solve_time", "solve_time_min", "wall_time", "iterations",
              "solver_status", "reason")


@dataclass
class BackendComparison:
    """Rows (one dict per backend, keys :data:`ROW_FIELDS`) and the reference eps."""

    x: np.ndarray
    rows: list
    best_eps: float | None
    formulate_time: float
    options: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"state": self.x.tolist(), "best_eps": self.best_eps,
                "formulate_time": self.formulate_time, "backends": self.rows}

    @property
    def any_optimal(self) -> bool:
        return any(r["status"] == "optimal" for r in self.rows)


def _row(name, **kw):
    row = dict.fromkeys(ROW_FIELDS)
    row.update(backend=name, **kw)
    return row


def compare_backends(problem: Problem, x, backends=None, *, repeat: int = 1, options=None,
                     progress=None, form=None) -> BackendComparison:
    """Solve Theorem 1 at ``x`` with each backend ``repeat`` times and tabulate the results.

    Parameters
    ----------
    backends : list of names, default every backend sdmpc knows (unavailable ones get a row
        with the reason).
    options : {backend name: {option: value}} passed to each backend's ``setup``.
    progress : optional callable ``progress(name)`` called before each backend runs.
    form : an already built ConicForm of ``problem`` (else built here, once).
    """
    if not isinstance(problem, Problem):
        raise ValueError(f"problem must be an sdmpc.Problem, got {type(problem).__name__}")
    if not isinstance(repeat, int) or repeat < 1:
        raise ValueError(f"repeat must be a positive integer, got {repeat!r}")
    names = list(_backends.names()) if backends is None else list(backends)
    options = dict(options or {})
    t0 = time.perf_counter()
    form = formulate(problem) if form is None else form
    formulate_time = time.perf_counter() - t0
    rows = []
    for name in names:
        if progress is not None:
            progress(name)
        why = _backends.reason(name)
        if why is not None:
            rows.append(_row(name, status="unavailable", reason=why))
            continue
        try:
            solver = _backends.get(name).setup(form, **options.get(name, {}))
            sols = [solver.solve(x) for _ in range(repeat)]
        except Exception as exc:  # a crashing backend is a row, not the end of the run
            rows.append(_row(name, status="error", reason=f"{type(exc).__name__}: {exc}"))
            continue
        sol = sols[-1]
        times = [s.solve_time for s in sols]
        rows.append(_row(
            name, status=sol.status, eps=None if not np.isfinite(sol.eps) else float(sol.eps),
            max_violation=float(sol.max_violation), scaled_violation=float(sol.scaled_violation),
            gap=sol.gap, setup_time=solver.setup_time, solve_time=statistics.median(times),
            solve_time_min=min(times), wall_time=statistics.median(s.wall_time for s in sols),
            iterations=sol.iterations, solver_status=sol.solver_status,
            reason="; ".join(sol.notes) or None,
        ))
    # the best certified eps: the smallest eps among certified-feasible points (each is a
    # valid upper bound on the optimum, so the smallest is the best)
    feasible = [r["eps"] for r in rows if r["status"] in ("optimal", "inaccurate") and r["eps"] is not None
                and r["max_violation"] <= TOL_VIOLATION and r["scaled_violation"] <= TOL_SCALED_VIOLATION]
    best = min(feasible) if feasible else None
    for r in rows:
        if best is not None and r["eps"] is not None:
            r["rel_dev"] = (r["eps"] - best) / abs(best)
    return BackendComparison(x=np.asarray(x, dtype=float).ravel(), rows=rows, best_eps=best,
                             formulate_time=formulate_time, options=options)
