"""Certified feasibility and bisection: the largest sampling interval (or any parameter) for
which Theorem 1 can be certified.

A verdict is only ever based on numpy-checked evidence:

* ``"feasible"``   — some backend returned a point whose certificate passes (every block of
  the LMIs, recomputed in numpy);
* ``"infeasible"`` — some backend returned a Farkas certificate that verifies in numpy;
* ``"unknown"``    — neither (a solver failed, or its claims did not verify).

Bisection assumes the feasible set of the parameter is an interval starting at ``lo`` (true
for delta_max: a certificate for delta_max covers every smaller interval, so feasibility is
monotone) and returns the bracket [certified feasible, not certified].
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import backends as _backends
from .formulation import DEFAULT_MARGIN, formulate
from .formulation.feasibility import stabilisation_form
from .problem import Problem, as_positive, as_state
from .solution import LMISolution, make_solution

__all__ = ["FeasibilityVerdict", "certified_feasibility", "bisect_feasible", "max_sampling_interval",
           "BisectionResult"]


@dataclass
class FeasibilityVerdict:
    verdict: str                      # "feasible" | "infeasible" | "unknown"
    evidence: dict                    # backend name -> LMISolution
    parameter: float | None = None

    @property
    def feasible(self) -> bool:
        return self.verdict == "feasible"

    def describe(self) -> str:
        parts = []
        for name, sol in self.evidence.items():
            if sol.status == "infeasible" and sol.farkas is not None:
                parts.append(f"{name}: infeasible, Farkas radius {sol.farkas.radius:.2g}")
            else:
                parts.append(f"{name}: {sol.status}, max_violation {sol.max_violation:.1e}, "
                             f"scaled {sol.scaled_violation:.1e}")
        return f"{self.verdict} ({'; '.join(parts)})"


def _solve_once(problem: Problem, x0, name: str, options: dict) -> LMISolution:
    cls = _backends.get(name)
    if x0 is None:
        # strict (13c), (13d) with the core's margin, M >= I: a sampled-data gain exists at all
        form = stabilisation_form(problem, margin=DEFAULT_MARGIN)
        solver = cls.setup(form, **options)
        raw = solver.solve_conic(form.h0)
        return make_solution(form, raw, form.h0, 1.0, np.zeros(problem.n), name)
    solver = cls.setup(formulate(problem), **options)
    return solver.solve(x0)


def certified_feasibility(problem: Problem, x0=None, backends=("clarabel", "cvxopt"),
                          options=None) -> FeasibilityVerdict:
    """Is Theorem 1 feasible for ``problem`` (at ``x0``; without it, (13c), (13d) alone)?

    Backends are tried in order until one certifies feasibility or verifies infeasibility.
    """
    if not isinstance(problem, Problem):
        raise ValueError(f"problem must be an sdmpc.Problem, got {type(problem).__name__}")
    if x0 is not None:
        x0 = as_state(x0, problem.n, "x0")
    names = [backends] if isinstance(backends, str) else list(backends)
    if not names:
        raise ValueError("backends must name at least one backend")
    options = dict(options or {})
    evidence = {}
    for name in names:
        sol = _solve_once(problem, x0, name, options.get(name, {}))
        evidence[name] = sol
        if sol.certificate is not None and sol.certificate.feasible:
            return FeasibilityVerdict("feasible", evidence)
        if sol.status == "infeasible":
            return FeasibilityVerdict("infeasible", evidence)
    return FeasibilityVerdict("unknown", evidence)


@dataclass
class BisectionResult:
    """``value``: the largest parameter certified feasible; ``upper``: the smallest tried that
    was not (None if even ``hi`` was feasible); ``history``: every verdict, in order."""

    value: float | None
    upper: float | None
    upper_verdict: str | None
    history: list = field(default_factory=list)

    def describe(self) -> str:
        if self.value is None:
            return "not certified feasible even at the lower end"
        up = "the upper end is feasible" if self.upper is None else \
            f"not certified at {self.upper:.6g} ({self.upper_verdict})"
        return f"certified feasible at {self.value:.6g}; {up}"


def bisect_feasible(make_problem, lo: float, hi: float, x0=None, *, rtol: float = 1e-3,
                    max_iter: int = 60, backends=("clarabel", "cvxopt"), options=None) -> BisectionResult:
    """Certified bisection over a scalar parameter of a family of problems.

    ``make_problem(value) -> Problem``; the feasible values are assumed to form an interval
    containing ``lo``. Stops when ``(upper - value) <= rtol * value``.
    """
    lo, hi = float(lo), float(hi)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ValueError(f"need finite lo < hi, got lo={lo!r}, hi={hi!r}")
    rtol = as_positive(rtol, "rtol")
    history = []

    def check(value):
        v = certified_feasibility(make_problem(value), x0, backends, options)
        v.parameter = value
        history.append(v)
        return v

    v_lo = check(lo)
    if not v_lo.feasible:
        return BisectionResult(None, lo, v_lo.verdict, history)
    v_hi = check(hi)
    if v_hi.feasible:
        return BisectionResult(hi, None, None, history)
    good, bad, bad_verdict = lo, hi, v_hi.verdict
    for _ in range(max_iter):
        if bad - good <= rtol * abs(good):
            break
        mid = 0.5 * (good + bad) if good <= 0 or bad / good < 4 else float(np.sqrt(good * bad))
        v = check(mid)
        if v.feasible:
            good = mid
        else:
            bad, bad_verdict = mid, v.verdict
    return BisectionResult(good, bad, bad_verdict, history)


def max_sampling_interval(problem: Problem, x0=None, *, lo: float | None = None, hi: float | None = None,
                          rtol: float = 1e-3, backends=("clarabel", "cvxopt"), options=None) -> BisectionResult:
    """The largest delta_max for which Theorem 1 is certified feasible (bisection).

    With ``x0``: the whole Theorem 1 at x0, (13a), (13b) included. Without: (13c), (13d)
    alone with M >= I (stabilisability by a sampled-data gain). ``lo`` defaults to
    1e-4 * problem.delta_max, ``hi`` to 10 * problem.delta_max.
    """
    if not isinstance(problem, Problem):
        raise ValueError(f"problem must be an sdmpc.Problem, got {type(problem).__name__}")
    lo = 1e-4 * problem.delta_max if lo is None else lo
    hi = 10 * problem.delta_max if hi is None else hi
    if not (lo > 0):
        raise ValueError(f"lo must be positive, got {lo!r}")
    return bisect_feasible(problem.with_delta_max, lo, hi, x0, rtol=rtol, backends=backends, options=options)
