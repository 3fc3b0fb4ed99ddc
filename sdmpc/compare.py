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
from .backends.base import check_state
from .formulation import TOL_SCALED_VIOLATION, TOL_VIOLATION, formulate
from .formulation.dual_repair import dual_anchors
from .problem import Problem, as_state

__all__ = ["compare_backends", "BackendComparison", "ROW_FIELDS", "compare_closed_loop",
           "CLOSED_LOOP_FIELDS", "CONTROLLERS"]

#: columns of a comparison row (and of the JSON "backends" list)
ROW_FIELDS = ("backend", "status", "eps", "rel_dev", "max_violation", "scaled_violation", "gap",
              "setup_time", "solve_time", "solve_time_min", "wall_time", "iterations", "repeats",
              "solver_status", "reason")

#: per-backend options a comparison uses unless the caller sets them: SCS's own default cap
#: (100 000 iterations) costs ~27 s per CSTR solve and still ends uncertified
COMPARE_DEFAULTS = {"scs": {"max_iters": 20_000}}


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


def _reason(sol) -> str | None:
    """The row's reason: why a solution is not optimal (``sol.reason``: the failing part of the
    status rule with its value against its tolerance) and the solve's notes, each once."""
    notes = "; ".join(sol.notes)
    parts = [notes] if sol.reason in notes else [sol.reason, notes]
    return "; ".join(p for p in parts if p) or None


def _row(name, **kw):
    row = dict.fromkeys(ROW_FIELDS)
    row.update(backend=name, **kw)
    return row


def compare_backends(problem: Problem, x, backends=None, *, repeat: int = 1, options=None,
                     progress=None, form=None, time_budget: float = 10.0) -> BackendComparison:
    """Solve Theorem 1 at ``x`` with each backend ``repeat`` times and tabulate the results.

    Parameters
    ----------
    backends : list of names, default every backend sdmpc knows (unavailable ones get a row
        with the reason).
    options : {backend name: {option: value}} passed to each backend's ``setup`` (on top of
        :data:`COMPARE_DEFAULTS`). Options for a backend not compared, or that its ``setup``
        refuses (ValueError, TypeError), are a ValueError, not a row.
    time_budget : seconds per backend: after the first solve, repeats stop once a backend has
        spent this long (the row's ``repeats`` says how many solves its times are over).
    progress : optional callable ``progress(name)`` called before each backend runs.
    form : an already built ConicForm of ``problem`` (else built here, once).

    A state Theorem 1 cannot be solved at (wrong length, NaN, zero, a norm a float cannot
    square) is a ValueError before any backend runs.
    """
    if not isinstance(problem, Problem):
        raise ValueError(f"problem must be an sdmpc.Problem, got {type(problem).__name__}")
    if not isinstance(repeat, int) or isinstance(repeat, bool) or repeat < 1:
        raise ValueError(f"repeat must be a positive integer, got {repeat!r}")
    if isinstance(time_budget, bool) or not (isinstance(time_budget, (int, float)) and time_budget >= 0
                                              and np.isfinite(time_budget)):
        raise ValueError(f"time_budget must be a finite number of seconds >= 0, got {time_budget!r}")
    # a bad state is the caller's error, not a row per backend
    x = check_state(x, problem.n)
    names = list(_backends.names()) if backends is None else list(backends)
    given = dict(options or {})
    stray = sorted(set(given) - set(names))
    if stray:
        raise ValueError(f"options for {stray}, which are not among the backends compared {names}")
    options = {name: {**COMPARE_DEFAULTS.get(name, {}), **opts}
               for name, opts in {**{k: {} for k in COMPARE_DEFAULTS}, **dict(options or {})}.items()}
    t0 = time.perf_counter()
    form = formulate(problem) if form is None else form
    # the certificate's dual anchors, once per form: counted here, not in the set-up time of
    # whichever backend happens to run first
    for f in (form, form.relaxed):
        if f is not None:
            dual_anchors(f)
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
        except (ValueError, TypeError) as exc:
            if given.get(name):   # the caller's own options are refused: their error, not a row
                raise ValueError(f"options {given[name]} for backend {name!r}: {exc}") from exc
            rows.append(_row(name, status="error", reason=f"{type(exc).__name__}: {exc}"))
            continue
        except Exception as exc:
            rows.append(_row(name, status="error", reason=f"{type(exc).__name__}: {exc}"))
            continue
        try:
            sols, spent = [], 0.0
            while len(sols) < repeat and (not sols or spent < time_budget):
                sols.append(solver.solve(x))
                spent += sols[-1].wall_time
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
            iterations=sol.iterations, repeats=len(sols), solver_status=sol.solver_status,
            reason=_reason(sol),
        ))
    # the best certified eps: the smallest eps among certified-feasible points (each is a
    # valid upper bound on the optimum, so the smallest is the best)
    feasible = [r["eps"] for r in rows if r["status"] in ("optimal", "inaccurate") and r["eps"] is not None
                and r["max_violation"] <= TOL_VIOLATION and r["scaled_violation"] <= TOL_SCALED_VIOLATION]
    best = min(feasible) if feasible else None
    for r in rows:
        if best is not None and r["eps"] is not None:
            # eps underflows to 0 at states of norm below ~1e-162 (eps = s^2 eps~): no ratio then
            r["rel_dev"] = (r["eps"] - best) / abs(best) if best != 0 else float("nan")
    return BackendComparison(x=x, rows=rows, best_eps=best,
                             formulate_time=formulate_time, options=options)


#: the controllers a closed-loop comparison runs
CONTROLLERS = ("online", "offline", "nominal")

#: columns of a closed-loop comparison row (JSON "closed_loop" list)
CLOSED_LOOP_FIELDS = ("controller", "backend", "J", "gamma0", "ratio", "max_constraint", "steps",
                      "step_time_median", "fallbacks", "converged", "error")


def compare_closed_loop(example, backends=None, controllers=("online",), *, seed: int = 0,
                        t_final: float = 2.0, sampling=None, uncertainty=None, x0=None,
                        simulator=None, progress=None, nominal_options=None) -> list:
    """Every (controller, backend) runs the same closed loop: same x0, same sampling intervals
    and the same uncertainty realisation (one seed). Returns one row per pair
    (keys :data:`CLOSED_LOOP_FIELDS`); a controller that raises gets a row with the error.
    ``backends=None``: :data:`sdmpc.backends.DEFAULT_BACKEND` alone.

    ``gamma0`` is gamma(t0) of the on-line MPC (a certified bound: J <= gamma0), eps_1 of the
    off-line table (Theorem 2 gives stability only, so J/eps_1 is reported, not checked) and
    empty for the nominal MPC (no guarantee).
    """
    from .mpc.base import CONVERGED_RATIO, initial_bound
    from .mpc.offline import OfflineMPC
    from .mpc.online import OnlineMPC
    from .sim import RandomVertices, Simulator, UniformSampling
    from .sim.simulate import check_t_final

    p = example.problem
    x0 = example.x0 if x0 is None else x0
    if x0 is None:
        raise ValueError(f"example {example.name!r} has no x0: give one")
    # bad arguments end the comparison here, before any loop, rather than filling every row
    x0 = as_state(x0, p.n, "x0")
    t_final = check_t_final(t_final)
    if sampling is None:
        sampling = UniformSampling(example.delta_min or 0.5 * p.delta_max, p.delta_max)
    sampling.validate(p)
    sim = simulator or Simulator(p)
    uncertainty = RandomVertices() if uncertainty is None else uncertainty
    backends = (_backends.DEFAULT_BACKEND,) if backends is None else tuple(backends)
    pairs = []
    for c in controllers:
        if c not in CONTROLLERS:
            raise ValueError(f"controllers must be among {', '.join(CONTROLLERS)}; got {c!r}")
        pairs += [(c, b) for b in backends] if c != "nominal" else [(c, "-")]
    rows = []
    for c, b in pairs:
        if progress is not None:
            progress(f"{c}/{b}")
        row = dict.fromkeys(CLOSED_LOOP_FIELDS)
        row.update(controller=c, backend=b)
        try:
            if b != "-" and _backends.reason(b) is not None:
                raise ValueError(f"backend unavailable: {_backends.reason(b)}")
            if c == "online":
                ctrl = OnlineMPC(p, backend=b)
            elif c == "offline":
                if example.offline_states is None:
                    raise ValueError(f"example {example.name!r} has no offline_states")
                ctrl = OfflineMPC.build(p, example.offline_states, backend=b)
            else:
                from .baselines import NominalMPC
                ctrl = NominalMPC(p, **(nominal_options or {}))
            traj = sim.run(ctrl, x0, t_final, sampling=sampling, uncertainty=uncertainty, seed=seed)
            gamma0 = initial_bound(ctrl)
            times = traj.controller_times
            row.update(J=float(traj.cost), gamma0=gamma0,
                       ratio=None if gamma0 is None else float(traj.cost) / gamma0,
                       max_constraint=float(traj.max_constraint), steps=len(traj.steps),
                       step_time_median=float(np.median(times)) if times.size else None,
                       fallbacks=int(traj.n_fallbacks),
                       converged=bool(np.linalg.norm(traj.x_final) <= CONVERGED_RATIO * np.linalg.norm(x0)))
            row["trajectory"] = traj
        except Exception as exc:  # a row with the reason; the comparison goes on
            row["error"] = f"{type(exc).__name__}: {exc}"
        rows.append(row)
    return rows
