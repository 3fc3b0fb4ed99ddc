"""On-line MPC (Theorem 1) on the paper's CSTR: closed loops for several seeds, as in Figure 2.

Each seed draws its own sampling intervals (uniform in [delta_min, delta_max] = [0.05, 0.1])
and its own uncertain vertex per interval; the controller (conic form and solver data built
once) solves Theorem 1 at every sampling instant. The script prints, per seed, the realised
cost against the certified bound gamma(t0), the largest constraint value between samples, the
number of fallbacks to the previous (K, P), and the controller time, and writes a PNG with the
states, the inputs with their bounds, the sampling instants and gamma(t_k).

    python examples/cstr_online.py [--seeds 3] [--t-final 3] [--backend ipm] [--cold] [--out cstr_online.png] [--dpi 120]

The default backend is sdmpc's own interior point, warm-started from the previous step
(``--cold`` switches warm starts off); ``--backend clarabel`` shows the on-line MPC's fallback
at work: Clarabel fails on some of the large-temperature states of these runs, and the
controller keeps the previous certified (K, P).
"""
from __future__ import annotations

import argparse

import numpy as np

import sdmpc
from sdmpc import plot
from sdmpc.sim import RandomVertices, Simulator, UniformSampling


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="number of seeded runs (seeds 0..N-1)")
    ap.add_argument("--t-final", type=float, default=3.0, help="simulated time in seconds")
    ap.add_argument("--backend", default="ipm", help="an sdmpc backend or chain, e.g. ipm, clarabel, clarabel+cvxopt")
    ap.add_argument("--cold", action="store_true", help="no warm starts from the previous step's solution")
    ap.add_argument("--out", default="cstr_online.png", help="PNG to write")
    ap.add_argument("--dpi", type=int, default=120, help="resolution of the PNG")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        ap.error("--seeds must be >= 1")

    ex = sdmpc.examples.cstr()
    p = ex.problem
    ctrl = sdmpc.OnlineMPC(p, backend=args.backend, warm_start=not args.cold)   # set up once
    sim = Simulator(p)                                     # integrator built once
    sampling = UniformSampling(ex.delta_min, p.delta_max)
    runs = []
    print(f"CSTR, on-line MPC ({args.backend}), x0 = {ex.x0.tolist()}, {sampling!r}, random vertex per interval")
    print(f"{'seed':>4} {'steps':>5} {'J':>9} {'gamma(t0)':>10} {'J/gamma(t0)':>11} {'max|Cx+Du|':>11} "
          f"{'|x(T)|':>9} {'fallbacks':>9} {'median ctrl ms':>14}")
    for seed in range(args.seeds):
        tr = sim.run(ctrl, ex.x0, args.t_final, sampling=sampling, uncertainty=RandomVertices(), seed=seed)
        runs.append(tr)
        g0 = tr.gamma[0]
        print(f"{seed:4d} {len(tr.steps):5d} {tr.cost:9.4g} {g0:10.6g} {tr.cost / g0:11.3e} "
              f"{tr.max_constraint:11.6f} {np.linalg.norm(tr.x_final):9.2e} {tr.n_fallbacks:9d} "
              f"{np.median(tr.controller_times) * 1e3:14.1f}")
    for tr in runs:
        for s in tr.steps:
            r = s["record"]
            if r["fallback"]:
                print(f"  seed {tr.seed} step {r['k']} (t = {s['t']:.3f}): kept the previous (K, P): "
                      f"{r['fallback_reason']}")
    fig = plot.trajectory(runs, p, title=f"CSTR, on-line MPC ({args.backend}): {args.seeds} seeded closed loops")
    fig.savefig(args.out, dpi=args.dpi)
    print(f"figure written to {args.out}")
    return runs


if __name__ == "__main__":
    main()
