"""Off-line look-up vs on-line MPC step vs a CVXPY-parametric re-solve, CSTR, one run.

Measured side by side on the same states (points inside the table's first ellipsoid):

* ``index(x)``: the table look-up alone (largest i with x^T M_i^-1 x <= 1);
* ``tab(x)``: the off-line controller call (look-up + u = K_i x + its record);
* batch ``index(X)`` of 10^5 states in one call (time per state);
* ``OnlineMPC(x)``: one on-line step of sdmpc (solve + certificate + gain, solver data reused),
  and the backend's own reported solve time;
* CVXPY-parametric: one CVXPY problem of the same conic program (sdmpc's ConicForm, the
  state-dependent parameter vector theta as a cvxpy.Parameter, DPP), re-solved with Clarabel
  (same tolerances as sdmpc's Clarabel backend) per state.

Prints medians and the ratios. Targets (issue 5): look-up <= 10 us per call and >= 1000x
faster than the CVXPY-parametric step. Usage: ``python benchmarks/offline_lookup.py [--quick]``.
"""
from __future__ import annotations

import argparse
import platform
import time
import timeit
import warnings

import numpy as np

import sdmpc
from sdmpc.mpc import FirstSolveError, InfeasibleStartError, OnlineMPC
from sdmpc.backends.clarabel_ import DEFAULTS as CLARABEL_DEFAULTS


def states_in_first_ellipsoid(tab, count, rng):
    """Points spread over all rings of the table: M_0^{1/2} (unit disc point) * 10^-u, u in [0, 3]."""
    n = tab.problem.n
    lam, V = np.linalg.eigh(tab.M[0])
    R = V * np.sqrt(lam)
    d = rng.standard_normal((count, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = 0.98 * 10 ** (-3 * rng.uniform(0, 1, (count, 1)))
    return (d * r) @ R.T


def cvxpy_problem(form, theta_value=None):
    """The ConicForm as a CVXPY problem: theta a Parameter (DPP: re-solves skip compiling) or,
    if given, a constant (a new problem per state, what a new user writes). The one CVXPY model
    every benchmark uses."""
    import cvxpy as cp

    y = cp.Variable(form.n_vars)
    theta = cp.Parameter(form.H.shape[1]) if theta_value is None else theta_value
    G, H = form.G.tocsr(), form.H.tocsr()
    cons = []
    for b in form.blocks:
        sl = b.span
        vec = form.h0[sl] + H[sl] @ theta + G[sl] @ y
        S = cp.reshape(vec, (b.size, b.size), order="F")
        cons.append(0.5 * (S + S.T) >> 0)
    return cp.Problem(cp.Minimize(form.c @ y), cons), theta, y


def cvxpy_parametric(form):
    """One CVXPY problem with theta a Parameter (see :func:`cvxpy_problem`)."""
    return cvxpy_problem(form)


def median_per_call(fn, number, repeat=7):
    return float(np.median(timeit.repeat(fn, number=number, repeat=repeat))) / number


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer solver states (smoke run)")
    args = ap.parse_args(argv)
    n_solve = 5 if args.quick else 20

    ex = sdmpc.examples.cstr()
    p = ex.problem
    t0 = time.perf_counter()
    tab = sdmpc.OfflineMPC.build(p, ex.offline_states)
    build_time = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    X = states_in_first_ellipsoid(tab, 50, rng)
    assert np.all(tab.index(X) >= 0)

    # ---- look-up: per-state medians over many calls, then the median over states
    look, call = [], []
    for x in X:
        look.append(median_per_call(lambda: tab.index(x), number=500, repeat=5))
        call.append(median_per_call(lambda: tab(x), number=500, repeat=5))
        tab.reset()
    t_index, t_call = float(np.median(look)), float(np.median(call))
    Xb = states_in_first_ellipsoid(tab, 100_000, rng)
    t_batch = median_per_call(lambda: tab.index(Xb), number=1, repeat=7) / Xb.shape[0]

    # ---- on-line MPC step (sdmpc), solver data reused
    ctrl = OnlineMPC(p, backend="clarabel")
    Xs = X[:n_solve]
    on_wall, on_solver, on_failed = [], [], []
    for x in Xs:
        ctrl.reset()                      # each state a first solve: no fallback logic involved
        t = time.perf_counter()
        try:
            ctrl(x)
        except (FirstSolveError, InfeasibleStartError) as exc:
            on_failed.append(f"{x.round(4).tolist()}: {str(exc)[:100]}")
            continue
        on_wall.append(time.perf_counter() - t)
        on_solver.append(ctrl.records[-1]["solve_time"])
    eps_sdmpc = [ctrl.solver.solve(x).eps for x in Xs[:3]]

    # ---- CVXPY-parametric re-solve of the same conic program
    import cvxpy as cp
    form = sdmpc.formulate(p)
    prob, theta, y = cvxpy_parametric(form)
    opts = {k: v for k, v in CLARABEL_DEFAULTS.items() if k != "verbose"}
    cv_wall, cv_eps, cv_status = [], [], []
    for j, x in enumerate(Xs):
        th, s = form.theta(x)
        theta.value = th
        t = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")          # "may be inaccurate": counted below
                prob.solve(solver="CLARABEL", **opts)
        except cp.error.SolverError:
            cv_status.append("SolverError")
            cv_eps.append(np.nan)
            continue                                     # left out of the median
        dt = time.perf_counter() - t
        cv_status.append(prob.status)
        if j > 0:                        # the first solve compiles the DPP problem
            cv_wall.append(dt)
        else:
            t_compile = dt
        cv_eps.append(float(prob.value) * s * s if prob.value is not None else np.nan)

    t_on, t_on_solver, t_cv = (float(np.median(v)) for v in (on_wall, on_solver, cv_wall))
    print(f"sdmpc offline look-up benchmark — CSTR, n_e = {len(tab)} ellipsoids; "
          f"{platform.processor() or platform.machine()}, python {platform.python_version()}, "
          f"numpy {np.__version__}")
    print(f"table build (Algorithm 1, {tab.backend}, {len(tab) - len(tab.not_certified_optimal())} of "
          f"{len(tab)} entries certified optimal): {build_time:.2f} s")
    rows = [
        ("look-up tab.index(x)", t_index, f"median over {len(X)} states x 5 x 500 calls"),
        ("controller call tab(x)", t_call, "look-up + K_i x + record"),
        ("batch tab.index(X), per state", t_batch, f"{Xb.shape[0]} states in one call"),
        ("on-line step OnlineMPC(x)", t_on, f"median over {len(on_wall)} states (solve + certificate + gain)"),
        ("  of which Clarabel's solve time", t_on_solver, "as reported by the solver"),
        ("CVXPY-parametric re-solve", t_cv, f"median over {len(cv_wall)} re-solves (DPP, Clarabel)"),
        ("  CVXPY first solve (compiles)", t_compile, "not in the median"),
    ]
    print(f"\n{'operation':36s} {'median':>12s}  {'vs look-up':>11s}  note")
    for name, t, note in rows:
        print(f"{name:36s} {t * 1e6:10.2f} us  {t / t_index:10.1f}x  {note}")
    print(f"\nCVXPY-parametric / look-up     = {t_cv / t_index:10.0f}x   (target >= 1000x)")
    print(f"CVXPY-parametric / tab(x) call = {t_cv / t_call:10.0f}x")
    print(f"on-line step / look-up         = {t_on / t_index:10.0f}x")
    print(f"look-up per call               = {t_index * 1e6:10.2f} us  (target <= 10 us)")
    if on_failed:
        print(f"on-line first solves without a certified solution (left out of the median): "
              f"{len(on_failed)} of {len(Xs)}")
        for line in on_failed:
            print(f"  {line}")
    bad = [st for st in cv_status if st != "optimal"]
    print(f"CVXPY statuses: {len(cv_status) - len(bad)} optimal, {len(bad)} other {sorted(set(bad))} "
          f"(failures left out of the median)")
    rel = [abs(a - b) / b for a, b in zip(cv_eps[:3], eps_sdmpc)]
    print(f"check: CVXPY-parametric eps vs sdmpc eps on the first 3 states, max rel. diff = {max(rel):.1e}")


if __name__ == "__main__":
    main()
