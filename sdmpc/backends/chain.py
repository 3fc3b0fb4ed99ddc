"""A chain of backends, ``"clarabel+cvxopt"``: at every solve the next one is tried when the
previous gave no certified answer.

Each member is set up once on the same ConicForm. A solve returns the first member's
solution that is "optimal" or (verified) "infeasible"; if none is, the first certified
feasible ("inaccurate" with a passing certificate) one, else the last member's answer. The
solution says which member answered (``sol.backend``) and the chain notes which failed.
Useful as a robust default for closed loops: e.g. Clarabel, fast but fragile on the CSTR at
large temperature states, backed by CVXOPT, slower but certified there.
"""
from __future__ import annotations

import time
from typing import ClassVar

from .base import Backend

__all__ = ["ChainBackend", "chain_class"]


class ChainBackend(Backend):
    members: ClassVar[tuple] = ()

    @classmethod
    def unavailable_reason(cls):
        from . import reason

        why = [f"{m}: {reason(m)}" for m in cls.members if reason(m) is not None]
        return "; ".join(why) or None

    def __init__(self, form, **options):
        from . import get

        unknown = set(options) - set(self.common_options)
        if unknown:
            raise ValueError(f"a backend chain takes only the common options {self.common_options}; "
                             f"solver options {sorted(unknown)} would be ambiguous (set up the members yourself)")
        t0 = time.perf_counter()
        self.form = form
        self.options = options
        self.solvers = [get(m).setup(form, **options) for m in self.members]
        self.setup_time = time.perf_counter() - t0

    def solve_conic(self, h):
        return self.solvers[0].solve_conic(h)

    def solve(self, x, *, M_prev=None):
        t0 = time.perf_counter()
        tried, feasible, sol = [], None, None
        for solver in self.solvers:
            sol = solver.solve(x, M_prev=M_prev)
            if sol.status in ("optimal", "infeasible"):
                break
            tried.append(f"{solver.name}: {sol.status}")
            if feasible is None and sol.certificate is not None and sol.certificate.feasible:
                feasible = sol
        else:
            sol = feasible or sol
        if tried:
            sol.notes.append(f"chain {self.name}: {'; '.join(tried)} before {sol.backend} answered")
        sol.setup_time = self.setup_time
        sol.wall_time = time.perf_counter() - t0
        return sol


def chain_class(members) -> type:
    """The Backend class of the chain ``members`` (names, tried in order)."""
    members = tuple(members)
    if len(members) < 2:
        raise ValueError(f"a chain needs at least two backends, got {list(members)}")
    return type(f"Chain[{'+'.join(members)}]", (ChainBackend,), {"name": "+".join(members), "members": members})
