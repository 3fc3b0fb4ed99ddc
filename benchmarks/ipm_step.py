"""sdmpc's own interior point (``ipm``) vs Clarabel, CVXOPT and CVXPY: one on-line MPC step, CSTR.

Measured side by side in one run, on the states of one closed loop (CSTR from x0, sampling
intervals uniform in [delta_min, delta_max], random vertex per interval, seed 0), simulated
with ``sdmpc.sim.simulate`` and ``OnlineMPC(backend="ipm", warm_start=True)``:

* ``ipm cold`` / ``ipm warm``: ``solver.solve(x)`` of the backend set up once (warm: from the
  previous step's (y, Z), states in closed-loop order);
* ``clarabel``, ``cvxopt``: sdmpc's native backends, set up once;
* ``CVXPY-parametric``: one ``cp.Problem`` of the same conic program (the state-dependent
  parameter vector theta as a ``cp.Parameter``, DPP, compiled once), re-solved by Clarabel with
  sdmpc's Clarabel settings, plus the gain K = L M^-1;
* ``CVXPY-naive``: the same problem built and compiled for every state (what a new user who
  writes the LMIs with the state as a constant pays), solved by Clarabel, plus the gain.

"solve + gain" is the step's wall time without sdmpc's numpy certificate (timed separately:
``certify`` on the same result); for the CVXPY rows there is no certificate. Prints medians,
ratios, iteration counts along the loop, agreement with the pinned eps, and a profile of one
cold ipm solve (where the time goes). Usage: ``python benchmarks/ipm_step.py [--quick]``.
"""
from __future__ import annotations

import argparse
import cProfile
import platform
import pstats
import time
import warnings

import numpy as np

import sdmpc
from sdmpc.backends.clarabel_ import DEFAULTS as CLARABEL_DEFAULTS
from sdmpc.formulation import certify
from sdmpc.mpc import OnlineMPC
from sdmpc.sim import RandomVertices, UniformSampling, simulate

PINNED_X0 = 2079.3077      # tests/test_regression_eps.py (clarabel and cvxopt agree to 1e-8)


def cvxpy_problem(form, theta_value=None):
    """The ConicForm as a CVXPY problem; theta a Parameter (DPP) or, if given, a constant."""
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


def gain(form, yv):
    M, L, _, _ = form.unpack(yv)
    return np.linalg.solve(M, L.T).T


def time_backend(solver, form, states):
    """Per state: (solve + gain) wall time, certificate time, iterations, eps, status."""
    out = []
    for x in states:
        t = time.perf_counter()
        sol = solver.solve(x)
        wall = time.perf_counter() - t
        theta, _ = form.theta(x)
        h = form.rhs(theta)
        t = time.perf_counter()
        if sol.y is not None:
            f = form.relaxed if sol.relaxed else form
            hh = h[form.relaxed_index] if sol.relaxed else h
            Z = None if sol.Z is None else (sol.Z[form.relaxed_index] if sol.relaxed else sol.Z)
            certify(f, sol.y, hh, Z)
        cert = time.perf_counter() - t
        out.append((wall - cert, cert, sol.iterations, sol.eps, sol.status))
    return out


def time_cvxpy(form, states, parametric):
    import cvxpy as cp

    opts = {k: v for k, v in CLARABEL_DEFAULTS.items() if k != "verbose"}
    if parametric:
        prob, theta, y = cvxpy_problem(form)
        th, _ = form.theta(states[0])
        theta.value = th
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver="CLARABEL", **opts)       # compiles the DPP problem (not timed)
    out = []
    for x in states:
        th, s = form.theta(x)
        t = time.perf_counter()
        if parametric:
            theta.value = th
        else:
            prob, _, y = cvxpy_problem(form, th)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver="CLARABEL", **opts)
            K = gain(form, y.value) if y.value is not None else None
        except cp.error.SolverError:
            K = None
        wall = time.perf_counter() - t
        eps = float(prob.value) * s * s if K is not None else np.nan
        it = prob.solver_stats.num_iters if prob.solver_stats is not None else None
        out.append((wall, 0.0, it, eps, prob.status))
    return out


def profile_cold(form, x, top=12):
    solver = sdmpc.backends.get("ipm").setup(form)
    solver.solve(x)
    pr = cProfile.Profile()
    pr.enable()
    for _ in range(3):
        solver.solve(x)
    pr.disable()
    st = pstats.Stats(pr)
    total = sum(v[2] for v in st.stats.values())
    rows = sorted(((v[2], f"{k[2]} ({k[0].split('/')[-1]}:{k[1]})") for k, v in st.stats.items()), reverse=True)
    print(f"\nprofile of 3 cold ipm solves at x0 (cProfile, own time; total {total * 1e3 / 3:.1f} ms per solve):")
    for t, name in rows[:top]:
        print(f"  {100 * t / total:5.1f} %  {name}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a shorter closed loop (smoke run)")
    args = ap.parse_args(argv)
    t_final = 0.6 if args.quick else 2.0
    ex = sdmpc.examples.cstr()
    p = ex.problem
    form = sdmpc.formulate(p)

    # ---- the closed loop: states and the warm-started iteration counts along it
    ctrl = OnlineMPC(p, backend="ipm", warm_start=True)
    simulate(p, ctrl, ex.x0, t_final=t_final, sampling=UniformSampling(ex.delta_min, p.delta_max),
             uncertainty=RandomVertices(), seed=0)
    states = [np.asarray(r["x"], dtype=float) for r in ctrl.records]
    loop_its = [r["iterations"] for r in ctrl.records]
    loop_status = [r["status"] for r in ctrl.records]
    loop_relaxed = [bool(r.get("relaxed")) for r in ctrl.records]

    results = {
        "ipm cold": time_backend(sdmpc.backends.get("ipm").setup(form), form, states),
        "ipm warm": time_backend(sdmpc.backends.get("ipm").setup(form, warm_start=True), form, states),
        "clarabel": time_backend(sdmpc.backends.get("clarabel").setup(form), form, states),
        "cvxopt": time_backend(sdmpc.backends.get("cvxopt").setup(form), form, states),
        "CVXPY-parametric": time_cvxpy(form, states, parametric=True),
        "CVXPY-naive": time_cvxpy(form, states, parametric=False),
    }

    print(f"sdmpc ipm on-line step benchmark — CSTR, {len(states)} closed-loop states "
          f"(|x| from {np.linalg.norm(states[0]):.2g} to {np.linalg.norm(states[-1]):.2g}); "
          f"{platform.machine()}, python {platform.python_version()}, numpy {np.__version__}")
    med = {k: float(np.median([r[0] for r in v])) for k, v in results.items()}
    ref_cold, ref_warm = med["ipm cold"], med["ipm warm"]
    print(f"{'method':18s} {'solve+gain ms':>13s} {'cert ms':>8s} {'iters':>6s} {'all optimal':>11s} "
          f"{'x ipm cold':>10s} {'x ipm warm':>10s}")
    for k, v in results.items():
        its = [r[2] for r in v if r[2] is not None]
        ok = all(r[4] == "optimal" for r in v)
        print(f"{k:18s} {med[k] * 1e3:13.2f} {np.median([r[1] for r in v]) * 1e3:8.2f} "
              f"{np.median(its) if its else float('nan'):6.0f} {str(ok):>11s} {med[k] / ref_cold:10.1f} "
              f"{med[k] / ref_warm:10.1f}")
    for k, v in results.items():
        st = sorted({str(r[4]) for r in v})
        if st != ["optimal"]:
            print(f"  {k}: statuses {st} ({sum(r[4] != 'optimal' for r in v)} of {len(v)} not optimal)")
    e_ipm, e_cla = results["ipm cold"][0][3], results["clarabel"][0][3]
    print(f"\neps at x0: ipm {e_ipm:.6f} (pinned {PINNED_X0}, rel {abs(e_ipm - PINNED_X0) / PINNED_X0:.1e}); "
          f"clarabel {e_cla:.6f}; ipm vs clarabel rel {abs(e_ipm - e_cla) / e_cla:.1e}")
    worst = max(abs(a[3] - b[3]) / abs(b[3]) for a, b in zip(results["ipm warm"], results["clarabel"]))
    print(f"largest relative eps difference ipm warm vs clarabel along the loop: {worst:.1e}")
    print(f"ratios: CVXPY-parametric / ipm warm = {med['CVXPY-parametric'] / ref_warm:.1f}x, "
          f"CVXPY-naive / ipm warm = {med['CVXPY-naive'] / ref_warm:.1f}x; "
          f"CVXPY-parametric / ipm cold = {med['CVXPY-parametric'] / ref_cold:.1f}x, "
          f"CVXPY-naive / ipm cold = {med['CVXPY-naive'] / ref_cold:.1f}x")
    cold_its = [r[2] for r in results["ipm cold"]]
    print(f"\nclosed loop OnlineMPC(ipm, warm_start=True): iterations per step {loop_its}")
    print(f"  relaxed form (no 13b) from step {loop_relaxed.index(True) if any(loop_relaxed) else '-'}; "
          f"statuses {sorted(set(loop_status))}")
    warm = loop_its[1:]          # every step after the first is warm-started (the relaxed form's
    # first solve from the full form's last solution)
    print(f"  warm steps: median {np.median(warm):.1f}, max {max(warm)}, {sum(i <= 12 for i in warm)} of "
          f"{len(warm)} <= 12; cold on the same states: median {np.median(cold_its):.0f}, max {max(cold_its)}")
    profile_cold(form, ex.x0)


if __name__ == "__main__":
    main()
