"""CVXOPT (native ``solvers.sdp``).

CVXOPT solves ``min c^T y  s.t.  hs_b - sum_i y_i Gs_b[:, i] >= 0`` with every block stored as
its full k x k matrix in column-major order — exactly the stacked layout of the ConicForm, so
``Gs = -G`` and ``hs = h`` split per block, with no triangle scaling. The dual ``zs`` comes
back in the same layout. The default Cholesky KKT solver breaks down on the CSTR
(design.md); the LDL one ("ldl") works and is the default here. Options are passed per call
(``options=``), never through CVXOPT's global ``solvers.options``.
"""
from __future__ import annotations

import time

import numpy as np

from ..solution import RawResult
from .base import Backend

#: tolerances tighter than CVXOPT's defaults (1e-7) so the 1e-7 certificate holds with room
DEFAULTS = {"show_progress": False, "abstol": 1e-8, "reltol": 1e-8, "feastol": 1e-8,
            "maxiters": 100, "refinement": 2}
KKT_SOLVERS = ("ldl", "ldl2", "qr", "chol", "chol2")


def _symmetric_from_lower(Z: np.ndarray) -> np.ndarray:
    low = np.tril(Z)
    return low + np.tril(Z, -1).T


class CvxoptBackend(Backend):
    name = "cvxopt"
    modules = ("cvxopt",)

    def _prepare(self, form, options):
        from cvxopt import matrix, solvers, spmatrix

        kkt = options.pop("kktsolver", "ldl")
        if kkt not in KKT_SOLVERS:
            raise ValueError(f"kktsolver must be one of {KKT_SOLVERS}, got {kkt!r}")
        opts = {**DEFAULTS, **options}
        G = form.G.tocsr()
        Gs, spans = [], []
        for b in form.blocks:
            Gb = (-G[b.span]).tocoo()
            Gs.append(spmatrix(Gb.data.tolist(), Gb.row.tolist(), Gb.col.tolist(), Gb.shape))
            spans.append((b.span, b.size))
        return {"solvers": solvers, "matrix": matrix, "c": matrix(form.c), "Gs": Gs,
                "spans": spans, "kkt": kkt, "options": opts}

    def _solve(self, data, h, warm):
        matrix = data["matrix"]
        hs = [matrix(h[span].reshape((k, k), order="F")) for span, k in data["spans"]]
        kwargs = {}
        if warm is not None:
            y, Z = warm
            kwargs["primalstart"] = {"x": matrix(y)}
            if Z is not None:
                # a strictly interior start is required: nudge the previous dual inside the cone
                kwargs["dualstart"] = {"zs": [matrix(Z[span].reshape((k, k), order="F") + 1e-8 * np.eye(k))
                                              for span, k in data["spans"]]}
        t0 = time.perf_counter()
        kkt = data["kkt"]
        try:
            res = data["solvers"].sdp(data["c"], Gs=data["Gs"], hs=hs, kktsolver=kkt,
                                      options=data["options"], **kwargs)
        except ArithmeticError:
            # LDL occasionally breaks down on a near-singular KKT system (seen: ZeroDivisionError
            # on a single-vertex problem at delta_max = 3e-3); QR is slower but robust
            if kkt == "qr":
                raise
            kkt = "qr"
            res = data["solvers"].sdp(data["c"], Gs=data["Gs"], hs=hs, kktsolver=kkt,
                                      options=data["options"], **kwargs)
        elapsed = time.perf_counter() - t0
        status = res["status"]
        if status == "optimal":
            outcome = "solved"
        elif status == "primal infeasible":
            outcome = "infeasible"
        elif status == "unknown" and res.get("x") is not None:
            outcome = "inaccurate"
        else:
            outcome = "failed"
        y = None if res.get("x") is None or outcome == "infeasible" else np.array(res["x"]).ravel()
        Z = None
        if res.get("zs") is not None and all(z is not None for z in res["zs"]):
            # CVXOPT references only the lower triangle of each symmetric block: rebuild the
            # full symmetric matrix from it (its upper triangle is not meaningful)
            Z = np.concatenate([_symmetric_from_lower(np.array(z)).ravel(order="F") for z in res["zs"]])
        return RawResult(y=y, Z=Z, outcome=outcome, solver_status=status,
                         iterations=res.get("iterations"), solve_time=elapsed, info={"kktsolver": kkt})
