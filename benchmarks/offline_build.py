"""Off-line table build (Algorithm 1): time, where it goes, and whether every entry is certified.

Problems: ``random_problem(8, 2)`` of benchmarks/scaling.py (seed 7: issue 15's target, an
off-line table at n = 8 built in <= 10 s), ten states along its first state x0 at the paper's
ratios 1, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.15, 0.1; and the CSTR with the paper's states
(``sdmpc.examples.cstr().offline_states``). Default backend path (``DEFAULT_BACKEND``).

Variants, side by side in one run (interleaved repeats):

* ``attempts``: ``OfflineMPC.build`` as it is (each entry tries the attempts of
  ``sdmpc.mpc.offline.attempts``: the ipm with a few option sets, then the chain's CVXOPT);
* ``chain once``: ``ipm_attempts=[{}]``, each member of the chain once with its defaults (the
  build before the attempts).

Per build: wall and CPU seconds (medians), entries certified optimal, entries that fell back
to CVXOPT, and the split of the wall time from ``tab.build_report`` (set-ups, the kernel's
solve time, certificates, the rest of each solve call: the cold start's dual anchor, state
set-up) plus, with ``--profile``, a cProfile of one build (cumulative seconds of the anchors'
Newton solves, the kernel, the certificates, the formulation). ``--held-out`` builds tables for
other seeded systems (not used to choose the attempts) and lists which attempt certified each
entry. The numba kernel is loaded before any timing (its compile is not a build time).

Usage: ``python benchmarks/offline_build.py [--repeats 3] [--before-repeats 1] [--profile]
[--held-out rp-8-8,rs-8-4,...]``
"""
from __future__ import annotations

import argparse
import cProfile
import os
import platform
import pstats
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import sdmpc  # noqa: E402
from sdmpc.backends import DEFAULT_BACKEND  # noqa: E402
from scaling import random_problem  # noqa: E402

RATIOS = np.array([1, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.15, 0.1])
VARIANTS = {"attempts": {}, "chain once": {"ipm_attempts": [{}]}}


def problem(name):
    """(problem, states) for "cstr", "rp-<n>-<seed>" (scaling.random_problem, states along its
    first state) or "rs-<n>-<seed>" (sdmpc.examples.random_system(n, 2, 2, seed, unstable=True),
    states along its x0)."""
    if name == "cstr":
        ex = sdmpc.examples.cstr()
        return ex.problem, ex.offline_states
    kind, n, seed = name.split("-")
    n, seed = int(n), int(seed)
    if kind == "rp":
        p, X = random_problem(n, 2, seed=seed)
        return p, RATIOS[:, None] * X[0]
    ex = sdmpc.examples.random_system(n, 2, 2, seed=seed, unstable=True)
    return ex.problem, RATIOS[:, None] * ex.x0


def build(p, states, **kw):
    """(table or None, wall s, CPU s, error message)."""
    t, c = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sdmpc.mpc.offline.OfflineEntryWarning)
        try:
            tab = sdmpc.OfflineMPC.build(p, states, **kw)
            err = ""
        except sdmpc.mpc.offline.OfflineBuildError as exc:
            tab, err = None, str(exc)[:200]
    return tab, time.perf_counter() - t, time.process_time() - c, err


def split(tab) -> dict:
    """Seconds of one build by part, from its build_report."""
    runs = [r for e in tab.build_report for r in e["runs"]]
    entry_wall = sum(e["wall_time"] for e in tab.build_report)
    out = {
        "set-ups": sum(r["setup_time"] for r in runs),
        "kernel (solve_time)": sum(r["solve_time"] for r in runs),
        "certificates": sum(r["certificate_time"] for r in runs),
        "rest of the solve calls": sum(r["wall_time"] - r["solve_time"] - r["certificate_time"] for r in runs),
    }
    out["formulation, numpy checks, table"] = tab.build_time - entry_wall
    return out


def properties(tab) -> str:
    """Certified optimal entries, nesting and recertification, as one string."""
    certs = tab.recertify()
    ok_cert = all(c.feasible for c in certs)
    nested = all(np.all(np.linalg.eigvalsh(tab.M[i - 1] - tab.M[i]) > 0) for i in range(1, len(tab)))
    bad = tab.not_certified_optimal()
    cvx = sum(1 for e in tab.build_report if e["attempt"].startswith("cvxopt"))
    polished = sum(1 for e in tab.build_report if e["polish"] is not None)
    return (f"{len(tab) - len(bad)}/{len(tab)} optimal{' (not: ' + str(bad) + ')' if bad else ''}, "
            f"recertified {ok_cert}, nested {nested}, cvxopt entries {cvx}, polished {polished}, "
            f"ipm runs {sum(len(e['runs']) for e in tab.build_report)}")


def profile_one(p, states):
    pr = cProfile.Profile()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pr.enable()
        tab = sdmpc.OfflineMPC.build(p, states)
        pr.disable()
    st = pstats.Stats(pr)
    want = {"_newton": "dual anchors: Newton solves (dual_repair._newton)",
            "hsd": "ipm kernel (kernel.hsd)",
            "certify": "certificates (certify, incl. the repair's anchors)",
            "formulate": "formulation (formulate, 2 forms)",
            "_numpy_checks": "build's numpy checks",
            "build": "whole build (OfflineMPC.build)"}
    rows = {}
    for (file, _, fn), (cc, nc, tt, ct, callers) in st.stats.items():
        if fn in want and ("sdmpc" in file):
            if fn == "build" and not file.endswith("table.py"):
                continue
            rows[want[fn]] = rows.get(want[fn], 0.0) + ct
    total = rows.get(want["build"], float("nan"))
    print(f"\nprofile of one build (cProfile, cumulative s; the anchors are also inside the kernel's "
          f"cold start and the certificates): build_time {tab.build_time:.2f} s")
    for k in want.values():
        if k in rows:
            print(f"  {k:55s} {rows[k]:7.2f} s  {rows[k] / total * 100:5.1f} %")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--before-repeats", type=int, default=1, help="repeats of 'chain once' (slow: CVXOPT)")
    ap.add_argument("--problems", default="rp-8-7,cstr")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--held-out", default="", help="comma-separated problem names, attempts variant only")
    args = ap.parse_args(argv)

    # the kernel is loaded (or compiled) here, outside every timing
    sdmpc.backends.get("ipm").setup(sdmpc.formulate(sdmpc.examples.cstr().problem))
    print(f"sdmpc off-line build benchmark; backend {DEFAULT_BACKEND}; "
          f"{platform.processor() or platform.machine()}, python {platform.python_version()}, "
          f"numpy {np.__version__}; load average {os.getloadavg()[0]:.1f} at start; "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    for name in args.problems.split(","):
        p, states = problem(name)
        res = {v: [] for v in VARIANTS}
        for r in range(max(args.repeats, args.before_repeats)):
            for v, kw in VARIANTS.items():
                if r < (args.repeats if v == "attempts" else args.before_repeats):
                    res[v].append(build(p, states, **kw))
        print(f"\n{name}: n = {p.n}, {len(states)} states, |x_1| = {np.linalg.norm(states[0]):.4g}")
        base = None
        for v, runs in res.items():
            if not runs:
                continue
            wall = float(np.median([r[1] for r in runs]))
            cpu = float(np.median([r[2] for r in runs]))
            base = base or (wall, cpu)
            tab = runs[-1][0]
            desc = properties(tab) if tab is not None else f"FAILED: {runs[-1][3]}"
            print(f"  {v:11s} wall {wall:7.2f} s  CPU {cpu:7.2f} s  (x{wall / base[0]:.2f} wall, "
                  f"x{cpu / base[1]:.2f} CPU vs attempts; {len(runs)} runs)  {desc}")
            if tab is not None:
                parts = split(tab)
                print("      split (last run, wall s): " + ", ".join(f"{k} {s:.2f}" for k, s in parts.items()))
                used = [e["attempt"] for e in tab.build_report]
                print(f"      kept per entry: {used}")
        if args.profile and name != "cstr":
            profile_one(p, states)
        sys.stdout.flush()
    if args.held_out:
        print("\nheld-out systems (attempts variant, one build each)")
        for name in args.held_out.split(","):
            p, states = problem(name)
            tab, wall, cpu, err = build(p, states)
            if tab is None:
                print(f"  {name:9s} wall {wall:6.2f} s CPU {cpu:6.2f} s  FAILED: {err}")
                continue
            used = [e["attempt"].replace("ipm ", "").replace("tol_dual=1e-09", "t9") for e in tab.build_report]
            print(f"  {name:9s} wall {wall:6.2f} s CPU {cpu:6.2f} s  {properties(tab)}; kept {used}")
            sys.stdout.flush()


if __name__ == "__main__":
    main()
