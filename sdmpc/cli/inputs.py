"""The command line's values, parsed and checked: each bad value is a :class:`UsageError`
naming its option (exit code 2)."""
from __future__ import annotations

import argparse
import json

import numpy as np

__all__ = ["EXIT_OK", "EXIT_PROBLEM", "EXIT_USAGE", "UsageError"]

EXIT_OK, EXIT_PROBLEM, EXIT_USAGE = 0, 1, 2

#: a closed loop of more sampling intervals than this is refused (a --t-final typo such as 1e9
#: would otherwise run for days); the guard divides t_final by the mean interval
MAX_STEPS = 1_000_000
#: the nominal MPC's condensed QP is dense in the horizon
MAX_HORIZON = 10_000


class UsageError(ValueError):
    """Bad command-line input (exit code 2)."""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (the contract of every sdmpc error), pointing to --help."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")



def _add_source(p: argparse.ArgumentParser):
    src = p.add_mutually_exclusive_group()
    src.add_argument("--example", metavar="NAME",
                     help="a built-in example: cstr, spring-mass, inverted-pendulum (default: cstr)")
    src.add_argument("--problem", metavar="FILE", help="a problem file (.json or .toml; schema in sdmpc.io)")


def _load(args):
    from .. import examples
    from ..io import load_example

    # "" is a given (empty) value, not an absent one: it must not select the default
    if args.problem is not None:
        try:
            return load_example(args.problem)
        except ValueError as exc:
            raise UsageError(f"--problem: {exc}") from None
    if args.example is not None:
        try:
            return examples.get(args.example)
        except ValueError as exc:
            raise UsageError(f"--example: {exc}") from None
    return examples.get("cstr")


def _vector(text: str | None, n: int, what: str):
    if text is None:
        return None
    try:
        v = np.array([float(t) for t in text.split(",")])
    except ValueError:
        raise UsageError(f"--{what} must be {n} comma-separated numbers, got {text!r}") from None
    if v.size != n:
        raise UsageError(f"--{what} must have {n} entries (the problem has n = {n}), got {v.size}")
    if not np.all(np.isfinite(v)):
        raise UsageError(f"--{what} must be finite numbers, got {text!r}")
    return v


def _sampling(text: str | None, ex):
    """The sampling schedule of ``--sampling``, checked against the problem's delta_max."""
    from ..sim import ConstantSampling, UniformSampling

    p = ex.problem
    if text is None:
        return UniformSampling(ex.delta_min or 0.5 * p.delta_max, p.delta_max)
    kind, _, rest = text.partition(":")
    try:
        vals = [float(v) for v in rest.split(",")] if rest else []
    except ValueError:
        raise UsageError(f"--sampling: numbers expected after ':', got {text!r}") from None
    try:
        if kind == "uniform" and len(vals) == 2:
            sampling = UniformSampling(*vals)
        elif kind == "constant" and len(vals) == 1:
            sampling = ConstantSampling(vals[0])
        else:
            raise UsageError(f"--sampling must be uniform:DMIN,DMAX or constant:DELTA, got {text!r}")
        sampling.validate(p)
    except UsageError:
        raise
    except ValueError as exc:
        raise UsageError(f"--sampling {text}: {exc}") from None
    return sampling


def _t_final(value: float, sampling) -> float:
    """``--t-final``: finite, positive, and not more than :data:`MAX_STEPS` mean intervals."""
    from ..sim import ConstantSampling, UniformSampling
    from ..sim.simulate import check_t_final

    try:
        check_t_final(value)
    except ValueError as exc:
        raise UsageError(f"--t-final: {exc}") from None
    if isinstance(sampling, ConstantSampling):
        mean = sampling.delta
    elif isinstance(sampling, UniformSampling):
        mean = 0.5 * (sampling.delta_min + sampling.delta_max)
    else:  # pragma: no cover - the CLI builds only the two above
        return value
    if value / mean > MAX_STEPS:
        raise UsageError(f"--t-final {value:g} would take about {value / mean:.3g} sampling intervals of "
                         f"mean length {mean:g} s; the limit is {MAX_STEPS:g}")
    return value


def _backend_names(text: str, flag: str) -> list:
    """``"clarabel,cvxopt+scs"`` -> names, each a known backend or chain; UsageError otherwise."""
    from .. import backends

    names = [b.strip().lower() for b in text.split(",")]
    if not any(names):
        raise UsageError(f"{flag} is empty; give backend names such as clarabel,cvxopt (known: {backends.names()})")
    if "" in names:
        raise UsageError(f"{flag} {text!r} has an empty name between commas")
    for b in names:
        try:
            backends.members(b)
        except ValueError as exc:
            raise UsageError(f"{flag} {b!r}: {exc}") from None
    return names


def _backend_name(text: str, flag: str) -> str:
    if "," in text:
        raise UsageError(f"{flag} takes one backend (a chain is written a+b), got {text!r}")
    return _backend_names(text, flag)[0]


def _uncertainty(text: str | None):
    from ..sim import FixedVertex, FixedWeights, RandomVertices

    if text is None or text == "random":
        return RandomVertices()
    kind, _, rest = text.partition(":")
    try:
        if kind == "vertex":
            return FixedVertex(int(rest))
        if kind == "weights":
            return FixedWeights([float(v) for v in rest.split(",")])
    except ValueError as exc:
        raise UsageError(f"--uncertainty {text!r}: {exc}") from None
    raise UsageError(f"--uncertainty must be random, vertex:L or weights:A1,A2,..., got {text!r}")


def _backend_options(items, run: list) -> dict:
    """``["scs.max_iters=5000", "clarabel.verbose=true"]`` -> {"scs": {"max_iters": 5000}, ...};
    each BACKEND must be one of ``run`` (an option for a backend that does not run would be lost)."""
    out = {}
    for item in items or ():
        key, sep, raw = item.partition("=")
        name, dot, opt = key.partition(".")
        if not (sep and dot and name and opt):
            raise UsageError(f"--option must look like BACKEND.NAME=VALUE, got {item!r}")
        if name.strip().lower() not in run:
            raise UsageError(f"--option {item!r}: backend {name!r} is not among the backends of this run {run}")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw                      # a bare string, e.g. kktsolver=ldl
        out.setdefault(name.lower(), {})[opt] = value
    return out


def _seed(text: str) -> int:
    value = int(text)
    if value < 0:
        raise ValueError(text)
    return value


_seed.__name__ = "non-negative integer"   # argparse names the type in its message


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise ValueError(text)
    return value


_positive_int.__name__ = "positive integer"
