"""OnlineMPC's step deadline with the ipm: its overhead, and what tight deadlines do.

The states of one CSTR closed loop (x0, sampling uniform in [delta_min, delta_max], random
vertex, seed 0, ``OnlineMPC(backend="ipm", warm_start=True)``) are replayed by controllers that
differ only in ``deadline``; all controllers take each state before the next one (interleaved),
each ``--repeats`` times over the loop. Printed per deadline: the median call time, the median
iteration budget, the share of steps applied / fallen back, and the number of misses; and the
overhead of a deadline that never binds (1 s) against none, and the cost of computing the
budget alone.

Usage: ``python benchmarks/deadline.py [--repeats 3]``.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

import sdmpc
from sdmpc.mpc import OnlineMPC
from sdmpc.sim import RandomVertices, UniformSampling, simulate


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    ex = sdmpc.examples.cstr()
    p = ex.problem
    ref = OnlineMPC(p, backend="ipm", warm_start=True)
    tr = simulate(p, ref, ex.x0, 1.0, UniformSampling(ex.delta_min, p.delta_max), RandomVertices(), seed=0)
    states = [s["x"] for s in tr.steps if np.any(s["x"])]
    step = float(np.median([r["time"] for r in ref.records[1:]]))
    print(f"CSTR closed loop, {len(states)} states, ipm warm; {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.1f}; {time.strftime('%Y-%m-%d %H:%M')}; reference median call {step * 1e3:.2f} ms")
    deadlines = [None, 1.0, 2 * step, step, 0.5 * step, 0.25 * step]
    ctrls = [OnlineMPC(p, backend="ipm", warm_start=True, deadline=d) for d in deadlines]
    cpu = {d: [] for d in deadlines}
    for _ in range(args.repeats):
        for c in ctrls:
            c.reset()
        for x in states:
            for d, c in zip(deadlines, ctrls):
                c0 = time.process_time()
                c(x)
                cpu[d].append(time.process_time() - c0)
    print(f"{'deadline':>14s} {'call ms':>8s} {'CPU ms':>7s} {'budget':>6s} {'applied':>7s} {'fallbacks':>9s} {'missed':>6s}")
    calls = {}
    for d, c in zip(deadlines, ctrls):
        # records of the last repeat (each repeat replays the same loop); steps after the first
        recs = c.records[1:]
        calls[d] = float(np.median([r["time"] for r in recs]))
        budgets = [r["iteration_budget"] for r in recs if r["iteration_budget"] is not None]
        label = "none" if d is None else f"{d * 1e3:.3g} ms"
        print(f"{label:>14s} {calls[d] * 1e3:8.3f} {np.median(cpu[d]) * 1e3:7.3f} {np.median(budgets) if budgets else float('nan'):6.0f} "
              f"{sum(r['accepted'] for r in recs):7d} {sum(r['fallback'] for r in recs):9d} "
              f"{sum(r['deadline_missed'] for r in recs):6d}")
    c = ctrls[1]
    t0 = time.perf_counter()
    for _ in range(10000):
        c._iteration_budget()
    t_budget = (time.perf_counter() - t0) / 10000
    c_none, c_one = np.median(cpu[None]), np.median(cpu[1.0])
    print(f"overhead of a deadline that never binds (1 s): wall {(calls[1.0] / calls[None] - 1) * 100:+.1f} % of the "
          f"call, CPU {(c_one / c_none - 1) * 100:+.1f} % ({(c_one - c_none) * 1e6:+.1f} us); computing the budget "
          f"alone: {t_budget * 1e6:.1f} us")


if __name__ == "__main__":
    main()
