"""Scaling study: formulation, setup and per-step solve time vs states and vertices.

Random open-loop unstable but stabilisable polytopic systems with fixed seeds:
``A0 = R + (0.3 - a(R)) I`` (R Gaussian / sqrt(n), a(.) the spectral abscissa, so a(A0) = 0.3),
``B`` Gaussian n x m (full rank), vertices ``A_l = A0 + 0.1 ||A0||_2 E_l / ||E_l||_2`` with
Gaussian E_l (two vertices: A0 +- the same perturbation); every (A_l, B) is checked
controllable (a new draw otherwise). Q = I, R = 0.1 I, delta_max = 0.1, |u_i| <= 5 (so (13b)
rows are present, as on the CSTR); the state x0 = 0.1 * (1, ..., 1) / sqrt(n) and two more
random states of that norm are solved.

Sweeps (m = 2): n in {2, 4, 8, 12, 16} with 2 vertices, and vertices in {2, 4, 8, 16} with
n = 4. Per point and backend: ``sdmpc.formulate`` time, ``setup`` time and the median of the
per-step solve (``Backend.solve`` wall time: solve + certificate; and the solver's own time),
status and iterations. Each point runs in a child process with a time budget (``--budget``
seconds); a point over budget is killed and reported as skipped (or as partial when at least
one solve ended in time), and the larger points of that backend in the same sweep are then
skipped with a note. The fitted growth exponents are the
least-squares slopes of log(time) against log(size) over the measured points. A log-log
figure is written to ``benchmarks/scaling.png``.

Usage: ``python benchmarks/scaling.py [--budget 60] [--backends clarabel,cvxopt,ipm]``.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform
import time

import numpy as np

SEED = 7
DELTA_MAX = 0.1
U_MAX = 5.0
STATES_N = (2, 4, 8, 12, 16)
VERTICES = (2, 4, 8, 16)


def random_problem(n, n_vertices, m=2, seed=SEED):
    """A random open-loop unstable (spectral abscissa 0.3), stabilisable polytopic problem."""
    import sdmpc

    rng = np.random.default_rng([seed, n, n_vertices, m])
    for _ in range(100):
        R = rng.standard_normal((n, n)) / np.sqrt(n)
        A0 = R + (0.3 - np.max(np.linalg.eigvals(R).real)) * np.eye(n)
        B = rng.standard_normal((n, m))
        if np.linalg.matrix_rank(B) < min(n, m):
            continue
        nrm = np.linalg.norm(A0, 2)
        if n_vertices == 2:
            E = rng.standard_normal((n, n))
            Es = [E, -E]
        else:
            Es = [rng.standard_normal((n, n)) for _ in range(n_vertices)]
        A = [A0 + 0.1 * nrm * E / np.linalg.norm(E, 2) for E in Es]
        ctrb_ok = all(np.linalg.matrix_rank(np.hstack([np.linalg.matrix_power(Al, k) @ B for k in range(n)])) == n
                      for Al in A)
        if ctrb_ok:
            p = sdmpc.Problem(A=A, B=B, Q=np.eye(n), R=0.1 * np.eye(m), delta_max=DELTA_MAX,
                              u_max=U_MAX * np.ones(m))
            d = rng.standard_normal((2, n))
            X = np.vstack([np.ones(n) / np.sqrt(n), d / np.linalg.norm(d, axis=1, keepdims=True)]) * 0.1
            return p, X
    raise RuntimeError(f"no stabilisable draw for n={n}, vertices={n_vertices}")


def measure_point(n, n_vertices, backend, queue):
    """Child process: formulation, setup and solve times of one point (put on ``queue``)."""
    import sdmpc

    p, X = random_problem(n, n_vertices)
    t0 = time.perf_counter()
    form = sdmpc.formulate(p)
    t_form = time.perf_counter() - t0
    t0 = time.perf_counter()
    solver = sdmpc.backends.get(backend).setup(form)
    t_setup = time.perf_counter() - t0
    queue.put(("form", form.n_vars, max(form.block_sizes), form.stack_size))
    walls, solves, its, statuses = [], [], [], []
    for x in X:
        sol = solver.solve(x)
        walls.append(sol.wall_time)
        solves.append(sol.solve_time)
        its.append(sol.iterations)
        statuses.append(sol.status)
        queue.put(("partial", t_form, t_setup, walls, solves, its, statuses))
    queue.put(("done", t_form, t_setup, walls, solves, its, statuses))


def run_point(n, nv, backend, budget):
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    proc = ctx.Process(target=measure_point, args=(n, nv, backend, q), daemon=True)
    t0 = time.perf_counter()
    proc.start()
    last, sizes = None, (-1, -1, -1)
    while True:
        remaining = budget - (time.perf_counter() - t0)
        if remaining <= 0:
            break
        try:
            msg = q.get(timeout=min(remaining, 1.0))
        except Exception:
            if not proc.is_alive() and q.empty():
                break
            continue
        if msg[0] == "form":
            sizes = msg[1:]
            continue
        last = msg
        if msg[0] == "done":
            break
    elapsed = time.perf_counter() - t0
    if proc.is_alive():
        proc.terminate()           # our own child, by its handle
        proc.join(5)
    else:
        proc.join()
    if last is None:
        return {"skipped": f"over the {budget:g} s budget after {elapsed:.0f} s before the first solve "
                           f"ended", "elapsed": elapsed}
    _, t_form, t_setup, walls, solves, its, statuses = last
    nvars, kmax, stack = sizes
    if last[0] != "done":
        # at least one solve ended within the budget: report it, marked partial
        statuses = statuses + [f"partial: {len(walls)} of 3 solves in budget"]
    return {"form": t_form, "setup": t_setup, "wall": float(np.median(walls)),
            "solve": float(np.median(solves)), "iters": float(np.median([i for i in its if i is not None] or [np.nan])),
            "status": "/".join(sorted(set(statuses))), "n_vars": nvars, "kmax": kmax, "stack": stack,
            "elapsed": elapsed}


def slope(sizes, values):
    s = np.array([a for a, v in zip(sizes, values) if v is not None and np.isfinite(v) and v > 0], dtype=float)
    v = np.array([v for v in values if v is not None and np.isfinite(v) and v > 0], dtype=float)
    if len(s) < 2:
        return float("nan")
    return float(np.polyfit(np.log(s), np.log(v), 1)[0])


def main(argv=None):
    import sdmpc

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=60.0, help="seconds per point and backend")
    ap.add_argument("--backends", default=None, help="comma-separated (default: clarabel, cvxopt, ipm if available)")
    ap.add_argument("--plot", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "scaling.png"))
    args = ap.parse_args(argv)
    avail = sdmpc.backends.available()
    backends = args.backends.split(",") if args.backends else [b for b in ("clarabel", "cvxopt", "ipm") if b in avail]

    sweeps = {"states n (2 vertices)": [(n, 2) for n in STATES_N],
              "vertices (n = 4)": [(4, v) for v in VERTICES]}
    results = {}
    print(f"sdmpc scaling study - random unstable systems (seed {SEED}), m = 2, delta_max = {DELTA_MAX}, "
          f"budget {args.budget:g} s per point; {platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.1f}")
    cache = {}
    for sweep, points in sweeps.items():
        print(f"\n== vs {sweep}")
        head = (f"{'backend':9s} {'n':>3s} {'vert':>4s} {'vars':>5s} {'kmax':>4s} {'formulate s':>11s} "
                f"{'setup s':>8s} {'step s':>9s} {'solver s':>9s} {'iters':>5s}  status")
        print(head)
        print("-" * len(head))
        for b in backends:
            over = None
            for n, nv in points:
                key = (b, n, nv)
                if over is not None:
                    r = {"skipped": f"not run: a smaller point was over budget ({over})"}
                elif key in cache:
                    r = cache[key]
                else:
                    r = cache[key] = run_point(n, nv, b, args.budget)
                results.setdefault((sweep, b), []).append(((n, nv), r))
                if "skipped" in r or "partial" in r["status"]:
                    over = over or f"n={n}, vertices={nv}"
                if "skipped" in r:
                    print(f"{b:9s} {n:3d} {nv:4d}  skipped: {r['skipped']}")
                    continue
                print(f"{b:9s} {n:3d} {nv:4d} {r['n_vars']:5d} {r['kmax']:4d} {r['form']:11.3f} "
                      f"{r['setup']:8.3f} {r['wall']:9.4f} {r['solve']:9.4f} {r['iters']:5.0f}  {r['status']}")

    print("\nfitted growth exponents (least-squares slope of log time vs log size, measured points):")
    print(f"{'sweep':24s} {'backend':9s} {'formulate':>9s} {'setup':>7s} {'step':>7s} {'solver':>7s}  points")
    for (sweep, b), rows in results.items():
        ok = [(sz, r) for sz, r in rows if "skipped" not in r]
        size = [sz[0] if sweep.startswith("states") else sz[1] for sz, _ in ok]
        ex = {k: slope(size, [r[k] for _, r in ok]) for k in ("form", "setup", "wall", "solve")}
        print(f"{sweep:24s} {b:9s} {ex['form']:9.2f} {ex['setup']:7.2f} {ex['wall']:7.2f} {ex['solve']:7.2f}  "
              f"{size}")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    styles = {"form": ("formulate", "-", "o"), "setup": ("setup", ":", "s"), "wall": ("per-step solve", "--", "^")}
    colors = dict(zip(backends, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    for ax, sweep in zip(axes, sweeps):
        for b in backends:
            ok = [(sz, r) for sz, r in results.get((sweep, b), []) if "skipped" not in r]
            if not ok:
                continue
            size = [sz[0] if sweep.startswith("states") else sz[1] for sz, _ in ok]
            for k, (label, ls, mk) in styles.items():
                if k == "form" and b != backends[0]:
                    continue              # formulation does not depend on the backend
                ax.loglog(size, [r[k] for _, r in ok], ls=ls, marker=mk, color="k" if k == "form" else colors[b],
                          label=label if k == "form" else f"{b} {label}")
        ax.set_xlabel("number of states n" if sweep.startswith("states") else "number of vertices (n = 4)")
        ax.set_ylabel("time [s]")
        ax.set_title(f"vs {sweep}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.plot, dpi=120)
    print(f"\nfigure: {args.plot}")


if __name__ == "__main__":
    main()
