"""On-line MPC closed loops, 10 seeds per system: cost against the bound, constraints, fallbacks, time.

For each system (the CSTR and the open-loop unstable inverted pendulum) and seeds 0..9: on-line
MPC (clarabel, set up once) from the example's x0, UniformSampling(delta_min, delta_max), a random
vertex per interval. Prints per system the worst J/gamma(t0), the worst max |C x + D u| over the
dense grid, the number of fallbacks to the previous (K, P) (and why), the median and 90th
percentile of the per-step controller time, and, side by side, the median solver-internal time
and the median time of one integrator call over a sampling interval (the simulator's share).

    python benchmarks/online_closed_loop.py [--seeds 10] [--backend clarabel] [--systems cstr ...]
"""
from __future__ import annotations

import argparse
import collections
import time

import numpy as np

import sdmpc
from sdmpc.sim import RandomVertices, Simulator, UniformSampling

T_FINAL = {"cstr": 3.0, "inverted-pendulum": 4.0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--backend", default="clarabel")
    ap.add_argument("--systems", nargs="+", default=list(T_FINAL), choices=list(T_FINAL))
    args = ap.parse_args(argv)
    rows = []
    for name in args.systems:
        ex = sdmpc.examples.get(name)
        p = ex.problem
        ctrl = sdmpc.OnlineMPC(p, backend=args.backend)
        sim = Simulator(p)
        ratios, maxc, xf, ctimes, stimes, reasons, steps = [], [], [], [], [], collections.Counter(), 0
        t0 = time.perf_counter()
        for seed in range(args.seeds):
            tr = sim.run(ctrl, ex.x0, T_FINAL[name], UniformSampling(ex.delta_min, p.delta_max),
                         RandomVertices(), seed=seed)
            ratios.append(tr.cost / tr.gamma[0])
            maxc.append(tr.max_constraint)
            xf.append(np.linalg.norm(tr.x_final) / np.linalg.norm(ex.x0))
            ctimes += list(tr.controller_times)
            stimes += [s["record"]["solve_time"] for s in tr.steps]
            steps += len(tr.steps)
            for s in tr.steps:
                r = s["record"]
                if r["fallback"]:
                    reasons[r["fallback_reason"].split(":")[0] + ": " + (r["solver_status"] or "?")] += 1
        wall = time.perf_counter() - t0
        # the simulator's share: one dense-grid integrator call over a full interval
        integ = sim.integrator
        x, u, a = ex.x0, np.ones(p.m), np.full(p.n_vertices, 1.0 / p.n_vertices)
        it = []
        for _ in range(50):
            c0 = time.perf_counter()
            integ.interval(x, u, a, p.delta_max)
            it.append(time.perf_counter() - c0)
        rows.append((name, args.seeds, T_FINAL[name], steps, max(ratios), min(ratios), max(maxc), max(xf),
                     sum(reasons.values()), dict(reasons), np.median(ctimes), np.percentile(ctimes, 90),
                     np.median(stimes), np.median(it), wall))
    print(f"on-line MPC ({args.backend}), UniformSampling(delta_min, delta_max), RandomVertices(), seeds 0..{args.seeds - 1}")
    print(f"{'system':18s} {'seeds':>5} {'t_f':>4} {'steps':>5} {'worst J/g0':>10} {'best J/g0':>10} "
          f"{'worst maxc':>11} {'worst |xT|/|x0|':>15} {'fallbacks':>9} {'ctrl med ms':>11} {'ctrl p90 ms':>11} "
          f"{'solver med ms':>13} {'integ med ms':>12} {'ctrl/integ':>10} {'wall s':>7}")
    for (name, ns, tf, st, wr, br, wc, wx, nf, why, cm, c90, sm, im, wall) in rows:
        print(f"{name:18s} {ns:5d} {tf:4.1f} {st:5d} {wr:10.4g} {br:10.4g} {wc:11.7f} {wx:15.2e} {nf:9d} "
              f"{cm * 1e3:11.1f} {c90 * 1e3:11.1f} {sm * 1e3:13.1f} {im * 1e3:12.2f} {cm / im:10.0f} {wall:7.1f}")
    for (name, *_rest) in rows:
        why = _rest[8]
        if why:
            print(f"fallbacks on {name}: {why}")


if __name__ == "__main__":
    main()
