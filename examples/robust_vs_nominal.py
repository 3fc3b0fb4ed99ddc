"""What the robust sampled-data MPC buys over a conventional nominal MPC, with numbers.

Two systems, three controllers each — the robust on-line MPC (Theorem 1), the robust off-line
table (Algorithm 1) and a nominal QP MPC (sdmpc.baselines.NominalMPC: exact ZOH model of ONE
vertex at the constant interval delta_max, horizon 20, DARE terminal cost, constraints at the
samples only) — under the same sampling intervals (uniform in [delta_min, delta_max]) and the
same realisation of the uncertainty:

* CSTR (open-loop stable): nominal model = the centroid, plant = a random vertex per interval.
  Expect differences in cost and constraint use, not failure.
* inverted pendulum (open-loop unstable, sdmpc.examples.inverted_pendulum): nominal model =
  vertex 1 (a = 1, b = 1.2, the "lab" model), plant = vertex 2 (a = 4, b = 0.8) throughout.
  The nominal MPC diverges; the robust MPC, certified for every vertex, does not.

    python examples/robust_vs_nominal.py [--seed 0] [--out robust_vs_nominal.png]
"""
from __future__ import annotations

import argparse

import numpy as np
from matplotlib.figure import Figure

import sdmpc
from sdmpc.baselines import NominalMPC
from sdmpc.plot import box_bounds
from sdmpc.sim import FixedVertex, RandomVertices, Simulator, UniformSampling

CASES = {
    "cstr": dict(nominal={}, uncertainty=RandomVertices(), t_final=3.0),
    "inverted-pendulum": dict(nominal={"vertex": 1}, uncertainty=FixedVertex(2), t_final=6.0),
}


def run_case(name, seed, backend):
    ex = sdmpc.examples.get(name)
    p, case = ex.problem, CASES[name]
    sim = Simulator(p)
    common = dict(sampling=UniformSampling(ex.delta_min, p.delta_max), uncertainty=case["uncertainty"], seed=seed)
    ctrls = {
        "robust on-line": sdmpc.OnlineMPC(p, backend=backend),
        "robust off-line": sdmpc.OfflineMPC.build(p, ex.offline_states, backend=backend),
        "nominal QP": NominalMPC(p, horizon=20, **case["nominal"]),
    }
    runs = {k: sim.run(c, ex.x0, case["t_final"], **common) for k, c in ctrls.items()}
    rows = []
    for k, tr in runs.items():
        c = ctrls[k]
        bound = tr.gamma[0] if k == "robust on-line" else (c.eps[0] if k == "robust off-line" else np.nan)
        rows.append((k, tr.cost, bound, tr.max_constraint, np.linalg.norm(tr.x_final) / np.linalg.norm(ex.x0),
                     np.median(tr.controller_times)))
    return ex, runs, rows


def print_table(name, rows):
    print(f"\n{name}")
    print(f"  {'controller':16s} {'J':>12s} {'bound':>10s} {'max|Cx+Du|':>11s} {'|x(T)|/|x0|':>12s} {'ms/step':>8s}")
    for k, J, b, mc, r, t in rows:
        flag = "  <-- constraint violated" if mc > 1 + 1e-6 else ""
        print(f"  {k:16s} {J:12.5g} {b:10.4g} {mc:11.4f} {r:12.2e} {1e3 * t:8.3f}{flag}")
    print("  bound: gamma(t0) for the on-line MPC (J <= bound guaranteed); eps_1 for the off-line table "
          "(stability only); none for the nominal MPC")


def figure(results):
    fig = Figure(figsize=(11, 7), layout="constrained")
    colours = {"robust on-line": "0.5", "robust off-line": "k", "nominal QP": "tab:red"}
    for col, (ex, runs, _) in enumerate(results):
        ax_x, ax_n = fig.add_subplot(2, 2, 1 + col), fig.add_subplot(2, 2, 3 + col)
        xb = box_bounds(ex.problem)[0]
        i = int(np.argmin(xb)) if np.isfinite(xb).any() else 0
        for k, tr in runs.items():
            ax_x.plot(tr.t, tr.x[:, i], color=colours[k], label=k, lw=1.4)
            ax_n.semilogy(tr.t, np.maximum(np.linalg.norm(tr.x, axis=1), 1e-16), color=colours[k], lw=1.4)
        if np.isfinite(xb[i]):
            for s in (1, -1):
                ax_x.axhline(s * xb[i], color="k", ls=":", lw=0.8)
            ax_x.set_ylim(-3 * xb[i], 3 * xb[i])
        ax_x.set_title(ex.name)
        ax_x.set_ylabel(f"$x_{i + 1}$")
        ax_n.set_ylabel("$\\|x\\|$")
        ax_n.set_xlabel("t")
        ax_x.grid(True, alpha=0.3)
        ax_n.grid(True, alpha=0.3)
        ax_x.legend(fontsize=8)
    fig.suptitle("robust sampled-data MPC vs nominal QP MPC (same sampling and uncertainty)")
    return fig


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--backend", default="clarabel")
    ap.add_argument("--out", default="robust_vs_nominal.png")
    args = ap.parse_args(argv)
    results = [run_case(name, args.seed, args.backend) for name in CASES]
    for (ex, _, rows) in results:
        print_table(ex.name, rows)
    figure(results).savefig(args.out, dpi=110)
    print(f"\nwrote {args.out}")
    return results


if __name__ == "__main__":
    main()
