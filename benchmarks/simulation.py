"""Closed-loop simulation speed: 200 sampling intervals of the CSTR under the off-line controller.

Measured side by side in one run (runs interleaved, medians over ``--repeats``):

* ``Simulator(p).run(tab, ...)`` with the integrator built once (the default CVODES/BDF
  settings of sdmpc.sim), split into integrator calls, controller calls and the rest (the
  simulator's own Python: weights, bookkeeping, the dense constraint check);
* the same with CVODES' Adams method (``Simulator(p, linear_multistep_method="adams")``,
  a user option) and with ``dense_points=1`` (no points between the samples);
* ``sdmpc.simulate(...)`` without a prebuilt simulator (builds the integrator per call);
* the integrator's build time alone.

Target (issue 7): 200 intervals <= 0.5 s. The accuracy of the variants is reported as their
largest relative deviation of the sampled states and of the cost from the default run.
Usage: ``python benchmarks/simulation.py [--repeats 7]``.
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import sdmpc
from sdmpc.sim import ConstantSampling, RandomVertices, Simulator

INTERVALS = 200


class TimedIntegrator:
    """Wraps a PlantIntegrator's ``interval``/``step`` to sum the time spent in them."""

    def __init__(self, integrator):
        self.total = 0.0
        for name in ("interval", "step"):
            fn = getattr(integrator, name)

            def timed(*a, _fn=fn, **k):
                t0 = time.perf_counter()
                out = _fn(*a, **k)
                self.total += time.perf_counter() - t0
                return out

            setattr(integrator, name, timed)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)

    ex = sdmpc.examples.cstr()
    p = ex.problem
    tab = sdmpc.OfflineMPC.build(p, ex.offline_states)
    delta = p.delta_max
    t_final = INTERVALS * delta
    kw = dict(sampling=ConstantSampling(delta), uncertainty=RandomVertices())

    t0 = time.perf_counter()
    sims = {"default (BDF, 10 dense points)": Simulator(p)}
    build = time.perf_counter() - t0
    sims["Adams (linear_multistep_method)"] = Simulator(p, linear_multistep_method="adams")
    sims["dense_points=1"] = Simulator(p, dense_points=1)
    timers = {k: TimedIntegrator(s.integrator) for k, s in sims.items()}

    res = {k: {"total": [], "integ": [], "ctrl": []} for k in sims}
    res["simulate() building its integrator"] = {"total": [], "integ": [], "ctrl": []}
    traj = {}
    for r in range(args.repeats):
        for k, sim in sims.items():
            timers[k].total = 0.0
            t0 = time.perf_counter()
            tr = sim.run(tab, ex.x0, t_final, seed=r, **kw)
            res[k]["total"].append(time.perf_counter() - t0)
            res[k]["integ"].append(timers[k].total)
            res[k]["ctrl"].append(float(tr.controller_times.sum()))
            if r == 0:
                traj[k] = tr
        t0 = time.perf_counter()
        tr = sdmpc.simulate(p, tab, ex.x0, t_final, seed=r, **kw)
        k = "simulate() building its integrator"
        res[k]["total"].append(time.perf_counter() - t0)
        res[k]["ctrl"].append(float(tr.controller_times.sum()))
        res[k]["integ"].append(np.nan)

    ref = traj["default (BDF, 10 dense points)"]
    assert len(ref.steps) == INTERVALS
    print(f"sdmpc simulation benchmark - CSTR, off-line controller ({len(tab)} ellipsoids), "
          f"{INTERVALS} intervals of {delta:g} s, random vertices; median of {args.repeats} runs; "
          f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
          f"python {platform.python_version()}")
    print(f"integrator build (Simulator(p)): {build * 1e3:.1f} ms\n")
    head = (f"{'variant':36s} {'total s':>8s} {'ratio':>6s} {'integr. s':>9s} {'ctrl s':>7s} "
            f"{'rest s':>7s} {'per interval':>13s} {'max dev x':>10s} {'dev cost':>9s}")
    print(head)
    print("-" * len(head))
    base = float(np.median(res["default (BDF, 10 dense points)"]["total"]))
    for k, v in res.items():
        tot, integ, ctrl = (float(np.median(v[q])) for q in ("total", "integ", "ctrl"))
        rest = tot - ctrl - (integ if np.isfinite(integ) else 0.0)
        dev_x = dev_c = "-"
        if k in traj:
            tr = traj[k]
            dev_x = f"{np.max(np.abs(tr.x_samples - ref.x_samples)) / np.max(np.abs(ref.x_samples)):.1e}"
            dev_c = f"{abs(tr.cost - ref.cost) / ref.cost:.1e}"
        integ_s = f"{integ:9.3f}" if np.isfinite(integ) else f"{'(incl.)':>9s}"
        print(f"{k:36s} {tot:8.3f} {tot / base:6.2f} {integ_s} {ctrl:7.3f} {rest:7.3f} "
              f"{tot / INTERVALS * 1e3:10.2f} ms {dev_x:>10s} {dev_c:>9s}")
    print(f"\ntarget: {INTERVALS} intervals <= 0.5 s; default run {base:.3f} s "
          f"({'met' if base <= 0.5 else 'NOT met'}); J = {ref.cost:.6g}, J/eps_1 = {ref.cost / tab.eps[0]:.3g}")


if __name__ == "__main__":
    main()
