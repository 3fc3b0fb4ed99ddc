"""Algorithm 1 of the paper: Theorem 1 solved at each off-line state under the nesting constraint.

Numerical policy (the same as the core's, :mod:`sdmpc.formulation.lmi`):

* the strict nesting ``M_{i-1} > M_i`` is the nesting block ``M_prev - M >= margin I`` of
  :func:`sdmpc.formulate` (``nesting=True``), imposed in the normalised coordinates of the
  solve at x_i (s = ||x_i||): the form's ``theta(x, M_prev)`` passes ``M_prev / s^2``, so the
  unnormalised ``M_{i-1}`` of the previous entry is handed over as it is;
* every entry must be certified: feasible by sdmpc's numpy certificate (an entry that is
  feasible but whose optimality is not certified is accepted with an
  :class:`OfflineEntryWarning`: Theorem 2 needs feasibility only), and
  on top of that the build checks in numpy, in the original coordinates, that
  ``M_{i-1} - M_i`` is positive definite (Cholesky) and that x_i lies in its own ellipsoid up to
  the membership tolerance. A step that fails any of these stops the build with
  :class:`OfflineBuildError` (index, state and the backend's evidence);
* each entry is solved by the attempts of :mod:`.attempts` (the ipm with a few option sets,
  then the chain's other members) until one is certified optimal; every entry's status, the
  attempt that gave it and why the others did not certify are in the build's report
  (:attr:`OfflineMPC.build_report`).
"""
from __future__ import annotations

import warnings
from functools import partial

import numpy as np

from ...formulation import formulate
from .attempts import EntrySolver
from .errors import OfflineBuildError, OfflineEntryWarning, format_state

__all__ = ["build_entries", "CERTIFICATE_FIELDS"]

#: the per-entry evidence the build records (and a table file stores)
CERTIFICATE_FIELDS = ("max_violation", "scaled_violation", "gap", "boundary", "nest_min_eig")


def build_entries(problem, X: np.ndarray, backend: str, *, margin: float, scale_delta: bool,
                  tol: float, options: dict, ipm_attempts=None) -> tuple:
    """The table's entries for the validated states ``X`` (outermost first), each certified.

    Returns ``(entries, certificates, report)``: dicts of arrays, ``entries`` with keys M, L, N,
    eps, K, M_inv (the constructor's arguments of :class:`~sdmpc.OfflineMPC`) and
    ``certificates`` with :data:`CERTIFICATE_FIELDS`; ``report`` a dict per entry (index,
    status, the attempt kept, the attempts tried before it with their reasons, wall time, and
    ``runs``: every attempt run with its status and times).
    Raises ValueError for a state not strictly inside the previous ellipsoid and
    :class:`OfflineBuildError` for a step that is not certified.
    """
    # each entry tries the backend's attempts in order (:mod:`.attempts`: the ipm with a few
    # option sets, then the chain's other members), solvers set up on first need
    entry_solver = EntrySolver(backend, options, ipm_attempts)
    # two forms, each built once: entry 0 has no nesting block (the paper's "ignored for
    # i = 1"), every later entry the block M_prev - M >= margin I
    first = formulate(problem, margin=margin, scale_delta=scale_delta)
    nested = None
    if X.shape[0] > 1:
        nested = formulate(problem, margin=margin, scale_delta=scale_delta, nesting=True)
    n_e = X.shape[0]
    out = {k: [] for k in ("M", "L", "N", "eps", "K", "M_inv")}
    cert = {k: np.full(n_e, np.nan) for k in CERTIFICATE_FIELDS}
    report = []
    M_prev = M_inv_prev = None
    for i, x in enumerate(X):
        if M_prev is not None:
            # Algorithm 1, step 1b: x_{i+1} strictly inside E_i, before solving at it
            q = float(x @ M_inv_prev @ x)
            if not q < 1.0:
                raise ValueError(
                    f"states[{i}] = {format_state(x)} is not strictly inside the ellipsoid of "
                    f"states[{i - 1}]: x^T M_{i - 1}^-1 x = {q:.10g} (Algorithm 1 needs < 1); "
                    f"choose a state closer to the origin")
        check = partial(_numpy_checks, x=x, M_prev=M_prev, tol=tol, i=i)
        outcome = entry_solver.solve(first if M_prev is None else nested, x, M_prev, check=check)
        sol = outcome.solution
        report.append({"index": i, "status": sol.status, "attempt": outcome.attempt,
                       "tried": list(outcome.tried), "reason": sol.reason,
                       "wall_time": outcome.wall_time, "runs": outcome.runs})
        where = f"step {i} of Algorithm 1 (states[{i}] = {format_state(x)})"
        if outcome.checked is None:
            failed = outcome.check_failure
            if failed is not None:
                # certified by the status rule, but the build's own numpy check failed
                raise OfflineBuildError(f"{where}: {failed}{_tried(outcome)}", i, x, sol)
            raise OfflineBuildError(
                f"{where} is {sol.status}, not certified: {sol.summary()}; worst block "
                f"{sol.worst_block or 'n/a'}; {sol.message or 'no further evidence'}",
                i, x, sol)
        if sol.status != "optimal":
            # Algorithm 1 and Theorem 2 need a feasible point, not the optimum: a certified
            # feasible entry is valid (only possibly larger than necessary); say so
            warnings.warn(f"{where}: certified feasible but optimality not certified by any "
                          f"attempt ({'; '.join(outcome.tried)}); kept {outcome.attempt}'s answer: "
                          f"the entry is valid, possibly not the smallest ellipsoid",
                          OfflineEntryWarning, stacklevel=3)
        M = sol.M
        Minv, lam, b = outcome.checked
        cert["nest_min_eig"][i] = lam
        cert["boundary"][i] = b
        cert["max_violation"][i] = sol.max_violation
        cert["scaled_violation"][i] = sol.scaled_violation
        cert["gap"][i] = np.nan if sol.gap is None else sol.gap
        for k, v in (("M", M), ("L", sol.L), ("N", sol.N), ("eps", sol.eps), ("K", sol.K),
                     ("M_inv", Minv)):
            out[k].append(v)
        M_prev, M_inv_prev = M, Minv
    return {k: np.array(v) for k, v in out.items()}, cert, report


def _tried(outcome) -> str:
    return f" (attempts: {'; '.join(outcome.tried)})" if len(outcome.tried) > 1 else ""


def _numpy_checks(sol, x, M_prev, tol, i):
    """The build's checks of a certified answer in numpy, in the original coordinates:
    ``(M^-1, lambda_min(M_prev - M) or nan, x^T M^-1 x)``, or a string saying what failed
    (M not positive definite, the nesting not positive definite, x outside its own ellipsoid
    by more than ``tol``)."""
    M = sol.M
    try:
        np.linalg.cholesky(M)
        Minv = np.linalg.inv(M)
    except np.linalg.LinAlgError:
        return "M is not positive definite in numpy"
    Minv = 0.5 * (Minv + Minv.T)
    lam = np.nan
    if M_prev is not None:
        D = 0.5 * ((M_prev - M) + (M_prev - M).T)
        lam = float(np.linalg.eigvalsh(D)[0])
        try:
            np.linalg.cholesky(D)
        except np.linalg.LinAlgError:
            return (f"nesting M_{i - 1} - M_{i} is not positive definite in numpy (smallest "
                    f"eigenvalue {lam:.3e}) although the certificate passed (max_violation "
                    f"{sol.max_violation:.2e}); try a larger margin")
    b = float(x @ Minv @ x)
    if not b <= 1.0 + tol:
        return (f"the state is not in its own ellipsoid, x^T M_{i}^-1 x = {b:.10g} > 1 + tol = "
                f"{1.0 + tol:.10g}")
    return Minv, lam, b
