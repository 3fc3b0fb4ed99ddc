"""The ``sdmpc`` command (also ``python -m sdmpc``).

Exit codes: 0 success; 1 the run found an infeasible or failed problem (e.g. no backend
certified an optimum); 2 bad usage or bad input.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_PROBLEM, EXIT_USAGE = 0, 1, 2


class UsageError(ValueError):
    """Bad command-line input (exit code 2)."""


# ----------------------------------------------------------------------------- helpers
def _add_source(p: argparse.ArgumentParser):
    src = p.add_mutually_exclusive_group()
    src.add_argument("--example", metavar="NAME",
                     help="a built-in example: cstr, spring-mass, inverted-pendulum (default: cstr)")
    src.add_argument("--problem", metavar="FILE", help="a problem file (.json or .toml; schema in sdmpc.io)")


def _load(args):
    from . import examples
    from .io import load_example

    if args.problem:
        return load_example(args.problem)
    return examples.get(args.example or "cstr")


def _vector(text: str | None, n: int, what: str):
    if text is None:
        return None
    try:
        v = np.array([float(t) for t in text.split(",")])
    except ValueError:
        raise UsageError(f"--{what} must be {n} comma-separated numbers, got {text!r}") from None
    if v.size != n:
        raise UsageError(f"--{what} must have {n} entries (the problem has n = {n}), got {v.size}")
    return v


def _fmt(value, spec):
    if value is None:
        return "-"
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    return format(value, spec)


def _print_rows(console, title, columns, rows):
    """A rich table (plain aligned text when output is not a terminal)."""
    from rich.table import Table

    table = Table(title=title, show_lines=False)
    for name, _, justify in columns:
        table.add_column(name, justify=justify)
    for r in rows:
        table.add_row(*[fmt(r) for _, fmt, _ in columns])
    console.print(table)


def _console():
    from rich.console import Console

    # a pipe or a file gets the full table, not one squeezed into 80 columns
    return Console(width=None if sys.stdout.isatty() else 160)


# ----------------------------------------------------------------------------- compare
def _cmd_compare(args) -> int:
    from rich.console import Console
    from rich.progress import Progress

    from . import backends
    from .compare import compare_backends

    ex = _load(args)
    x = _vector(args.state, ex.problem.n, "state")
    if x is None:
        if ex.x0 is None:
            raise UsageError(f"example {ex.name!r} has no x0: give --state")
        x = ex.x0
    names = None
    if args.backends:
        names = [b.strip().lower() for b in args.backends.split(",") if b.strip()]
        unknown = [b for b in names if b not in backends.names()]
        if unknown:
            raise UsageError(f"--backends: unknown backend(s) {unknown}; known: {backends.names()}")
    console = _console()
    with Progress(console=Console(stderr=True), transient=True) as bar:
        todo = names or backends.names()
        task = bar.add_task("solving", total=len(todo))

        def progress(name):
            bar.update(task, description=f"solving with {name}", advance=0)
            if progress.started:
                bar.advance(task)
            progress.started = True
        progress.started = False
        result = compare_backends(ex.problem, x, names, repeat=args.repeat, progress=progress)
        bar.advance(task)
    out = {"example": ex.name, "problem": ex.problem.fingerprint(), **result.to_dict()}

    cols = [
        ("backend", lambda r: r["backend"], "left"),
        ("status", lambda r: r["status"], "left"),
        ("eps", lambda r: _fmt(r["eps"], ".8g"), "right"),
        ("rel_dev", lambda r: _fmt(r["rel_dev"], ".1e"), "right"),
        ("max_viol", lambda r: _fmt(r["max_violation"], ".1e"), "right"),
        ("scaled_viol", lambda r: _fmt(r["scaled_violation"], ".1e"), "right"),
        ("gap", lambda r: _fmt(r["gap"], ".1e"), "right"),
        ("setup ms", lambda r: _fmt(None if r["setup_time"] is None else 1e3 * r["setup_time"], ".1f"), "right"),
        ("solve ms (med)", lambda r: _fmt(None if r["solve_time"] is None else 1e3 * r["solve_time"], ".1f"), "right"),
        ("solve ms (min)", lambda r: _fmt(None if r["solve_time_min"] is None else 1e3 * r["solve_time_min"], ".1f"), "right"),
        ("iter", lambda r: _fmt(r["iterations"], "d"), "right"),
    ]
    title = (f"Theorem 1 on {ex.name} at x = {np.array2string(np.asarray(x), precision=4)} "
             f"(repeat {args.repeat}); best certified eps = {_fmt(result.best_eps, '.8g')}")
    _print_rows(console, title, cols, result.rows)
    for r in result.rows:
        if r["reason"]:
            console.print(f"  [bold]{r['backend']}[/bold]: {r['reason']}", highlight=False)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2, default=float) + "\n")
        console.print(f"wrote {args.json}")
    return EXIT_OK if result.any_optimal else EXIT_PROBLEM


# ----------------------------------------------------------------------------- masi
def _cmd_masi(args) -> int:
    from .feasibility import max_sampling_interval

    ex = _load(args)
    x0 = None
    if not args.stabilisability:
        x0 = _vector(args.state, ex.problem.n, "state")
        x0 = ex.x0 if x0 is None else x0
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    res = max_sampling_interval(ex.problem, x0, lo=args.lo, hi=args.hi, rtol=args.rtol, backends=backends)
    what = "(13c), (13d) alone (stabilisability)" if x0 is None else \
        f"Theorem 1 at x0 = {np.array2string(np.asarray(x0), precision=4)}"
    print(f"{ex.name}: largest delta_max with {what} certified feasible:")
    print(f"  {res.describe()}")
    for v in res.history:
        print(f"    delta_max = {v.parameter:.6g}: {v.describe()}")
    if args.json:
        Path(args.json).write_text(json.dumps({
            "example": ex.name, "x0": None if x0 is None else np.asarray(x0).tolist(),
            "value": res.value, "upper": res.upper, "upper_verdict": res.upper_verdict,
            "history": [{"delta_max": v.parameter, "verdict": v.verdict} for v in res.history]}, indent=2) + "\n")
    return EXIT_OK if res.value is not None else EXIT_PROBLEM


# ----------------------------------------------------------------------------- campaign
def _cmd_campaign(args) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from .campaign import CampaignSpec, histogram, run_campaign, summarise
    from .io import example_to_dict

    ex = _load(args)
    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    backends = tuple(b.strip().lower() for b in args.backends.split(",") if b.strip())
    states = None
    if args.initial_states not in ("ellipsoid", "file"):
        if not Path(args.initial_states).is_file():
            raise UsageError(f"--initial-states must be 'ellipsoid' or a file of states, got {args.initial_states!r}")
        try:
            states = tuple(map(tuple, np.atleast_2d(np.loadtxt(args.initial_states, delimiter=",", ndmin=2))))
        except ValueError as exc:
            raise UsageError(f"--initial-states file {args.initial_states!r}: {exc}") from None
        if any(len(s) != ex.problem.n for s in states):
            raise UsageError(f"--initial-states file: every line must hold {ex.problem.n} comma-separated numbers")
    elif args.initial_states == "file":
        raise UsageError("--initial-states file needs a path: --initial-states states.csv")
    spec = CampaignSpec(example=example_to_dict(ex), controllers=controllers, backends=backends,
                        runs=args.runs, seed=args.seed, t_final=args.t_final,
                        initial_states="file" if states else "ellipsoid", states=states)
    columns = [TextColumn("runs"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn()]
    with Progress(*columns, console=_console_err()) as bar:
        task = bar.add_task("runs", total=len(spec.tasks()))
        store = run_campaign(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                             progress=lambda done, total: bar.update(task, completed=done))
    summary = summarise(store.rows)
    print(f"campaign {spec.fingerprint()} on {ex.name}; results in {store.path}")
    for line in summary.lines():
        print(line)
    png = Path(args.out) / "ratios.png"
    histogram(summary, png)
    print(f"wrote {png}")
    bad = summary.errors or summary.guarantee_violations or summary.constraint_violations
    return EXIT_PROBLEM if bad else EXIT_OK


def _console_err():
    from rich.console import Console

    return Console(stderr=True)


# ----------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sdmpc",
        description="Robust sampled-data MPC by LMIs (Raff, Sinz, Allgower): compare SDP backends, "
                    "simulate closed loops, build off-line tables.",
        epilog="Exit codes: 0 success, 1 infeasible or failed problem, 2 bad usage or input.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("compare", help="solve Theorem 1 with several SDP backends, side by side",
                       description="Solve Theorem 1 at one state with several SDP backends and "
                                   "tabulate status, eps, certificate and times. Exit code 1 when "
                                   "no backend certified an optimum.")
    _add_source(p)
    p.add_argument("--state", metavar="X1,X2,...", help="the state (default: the example's x0)")
    p.add_argument("--backends", metavar="B1,B2,...",
                   help="backends to run (default: every known backend; unavailable ones are listed with the reason)")
    p.add_argument("--repeat", type=int, default=3, metavar="N",
                   help="solves per backend; times are median and min over them (default 3)")
    p.add_argument("--json", metavar="OUT", help="also write the results as JSON")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("masi", help="largest sampling interval for which Theorem 1 is certified feasible",
                       description="Certified bisection on delta_max: feasibility from a numpy-checked "
                                   "certificate, infeasibility from a numpy-checked Farkas certificate. "
                                   "Exit code 1 when not even --lo is certified feasible.")
    _add_source(p)
    p.add_argument("--state", metavar="X1,X2,...", help="the state for (13a), (13b) (default: the example's x0)")
    p.add_argument("--stabilisability", action="store_true",
                   help="(13c), (13d) alone with M >= I: no state, no constraint rows")
    p.add_argument("--lo", type=float, default=None, help="lower end (default 1e-4 delta_max)")
    p.add_argument("--hi", type=float, default=None, help="upper end (default 10 delta_max)")
    p.add_argument("--rtol", type=float, default=1e-3, help="relative width of the final bracket (default 1e-3)")
    p.add_argument("--backends", default="clarabel,cvxopt", metavar="B1,B2",
                   help="backends tried in order at each point (default clarabel,cvxopt)")
    p.add_argument("--json", metavar="OUT", help="also write the result as JSON")
    p.set_defaults(func=_cmd_masi)

    p = sub.add_parser("campaign", help="Monte Carlo closed-loop campaign (in process or on Dask)",
                       description="Run N closed loops per controller and backend, each determined by "
                                   "(seed, run index); rows are written to OUT/runs.csv as runs finish and "
                                   "a re-run skips those already there. Exit code 1 if a run raised, an "
                                   "on-line run exceeded its bound gamma(t0), or a robust run violated a "
                                   "constraint.")
    _add_source(p)
    p.add_argument("--controllers", default="online,offline", help="online, offline, nominal (default online,offline)")
    p.add_argument("--backends", default="clarabel", metavar="B1,B2", help="SDP backends (default clarabel)")
    p.add_argument("--runs", type=int, default=20, help="runs (default 20)")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument("--initial-states", default="ellipsoid", metavar="ellipsoid|FILE",
                   help="draw x0 uniformly in the certified region (first off-line ellipsoid, else the "
                        "on-line E(t0) at the example's x0), or read them from a CSV file")
    p.add_argument("--t-final", type=float, default=2.0, help="simulated time per run (default 2 s)")
    p.add_argument("--out", default="campaign-out", help="result directory (default ./campaign-out)")
    p.add_argument("--workers", type=int, default=1, help="local Dask workers (default 1: in process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler")
    p.set_defaults(func=_cmd_campaign)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "repeat", 1) is not None and getattr(args, "repeat", 1) < 1:
        parser.error("--repeat must be >= 1")
    try:
        return args.func(args)
    except ValueError as exc:  # bad input (files, states, options): a clear message, exit 2
        print(f"sdmpc {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        sys.stderr.close()
        return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
