"""sdmpc's own primal-dual interior-point method for small dense block-diagonal SDPs.

The problem is the ConicForm as it stands, ``min c^T y  s.t.  S = h + G y >= 0`` (every block
PSD), with the dual ``max -<h, Z>  s.t.  G^T vec(Z) = c, Z >= 0``. On the CSTR it has 16
unknowns and 11 blocks of sizes 3, 10 and 12: general-purpose solvers spend most of their
time on interfaces and sparse KKT machinery, while the Schur complement here is a 16 x 16
matrix. The whole solve (start point, iterations, stopping) is one numba-compiled call
(:func:`_hsd`); Python only prepares the data once per form and turns the result into a
RawResult. The method:

* the **homogeneous self-dual embedding** (as CVXOPT's ``conelp``; variables y, S, Z, tau,
  kappa): any interior start works, and an infeasible problem ends with ``kappa/tau`` large and
  a Farkas certificate ``Z`` (``G^T Z ~ 0``, ``<h, Z> < 0``) that
  :func:`sdmpc.formulation.check_farkas` verifies;
* the **Nesterov-Todd scaling** per block, as in CVXOPT from the Cholesky factors
  ``S = Ls Ls^T``, ``Z = Lz Lz^T`` and the SVD ``Lz^T Ls = U diag(lam) V^T``:
  ``R^-1 = lam^-1/2 U^T Lz^T`` gives ``R^-1 S R^-T = R^T Z R = diag(lam)``. The SVD is an
  eigen-decomposition of ``(Lz^T Ls)^T (Lz^T Ls)`` (Householder + implicit QL) refined by
  one-sided Jacobi sweeps to full accuracy (:func:`_nt`). The scaling is updated
  multiplicatively in the scaled space (the small eigenvalues of S and Z stay accurate), S and
  Z additively (the residuals fall by the factor the Newton step aims for);
* the **Schur complement** ``M_ij = <P_i, P_j>``, ``P_i = R^-1 F_i R^-T`` (F_i the block
  columns of G): ``R^-1 F_i`` from the sparse F_i, then one BLAS product per block for all its
  unknowns, and ``M = B B^T`` (B = [svec P_i], upper triangles with off-diagonals times sqrt 2:
  half the columns of full storage) by BLAS; Cholesky after Jacobi scaling;
* **Mehrotra's predictor-corrector** (sigma = (1 - alpha_affine)^3, second-order correction in
  the scaled space; when the correction blocks the step, the plain centred direction is tried);
  exact step lengths: a Cholesky test of ``I + a lam^-1/2 dX lam^-1/2`` per block, and for the
  blocks that fail it the smallest eigenvalue (tridiagonalisation + Sturm bisection);
* the primal step taken from the linearised equation ``dS = G dy + h dtau + r`` itself (the
  primal residual then falls exactly as the Newton step intends); the dual residual is the
  last to converge and is removed by the certificate's dual repair, as for every backend;
* a **warm start** (``warm_start=True``) from a well-centred iterate of the previous solve
  (the first one with relative gap and primal residual below ``warm_gap``), not from its
  optimum on the boundary of the cone: S = h + G y and Z are moved to the interior
  (eigenvalues floored at ``warm_floor`` / ``warm_floor_dual`` relative to each block's
  largest) and the embedding restarts there with tau = 1, kappa = <S, Z>/nu; the relaxed
  form's first solve starts from the full form's last point.

On the CSTR closed loop of benchmarks/ipm_step.py (2026-12-15): 9 warm / 18 cold iterations,
~0.16 ms per iteration (~45 % of it the NT scaling update with its per-block
eigen-decompositions), 2.2 ms per warm step with sdmpc's Python around it;
benchmarks/README.md has the profile. The
first solve in a fresh environment compiles the kernel (~30 s; numba caches it in
__pycache__). A backend instance holds its workspace (``_Data.ws``): one solve at a time per
instance.

Near the optimum the Schur complement's condition number passes 1/eps_machine and progress
stops at relative accuracies of about 1e-9 on the CSTR; the method then returns its best
iterate (solver status "stalled" or the Schur complement's failure, outcome "inaccurate"), and
sdmpc's certificate decides as for every backend: the status is never taken from this
module's word.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

from ..solution import RawResult
from .base import Backend

#: Defaults. Residuals are measured like the certificate measures them (max-norm, relative
#: to max(1, ||h||_inf) and max(1, ||c||_inf)), with room below its 1e-7 / 1e-6 tolerances.
DEFAULTS = {
    "max_iter": 60,          # iteration cap (cold CSTR solves need ~30)
    "tol_feas": 1e-11,       # primal residual ||S - h - G y||_inf, relative (tight: OfflineMPC's
                             # x^T M^-1 x <= 1 + 1e-6 check amplifies it by ||M^-1 x||^2 ~ 1e4)
    "tol_dual": 1e-5,        # dual residual ||G^T Z - c||_inf, relative (the certificate repairs it)
    "tol_gap": 1e-8,         # relative duality gap |c^T y + <h, Z>|
    "tol_compl": 1e-7,       # relative complementarity <S, Z>
    "tol_infeas": 1e-8,      # ||G^T Z||_inf / -<h, Z> for a Farkas certificate (check_farkas
                             # needs ||.||_2 <= 1e-6; 1e-9 was out of reach on some start points)
    "step": 0.98,            # fraction of the step to the boundary of the cone (exact step
                             # lengths; 0.97-0.985 equal on warm closed loops, 0.99: +1 iteration)
    "dual_start": 100.0,     # cold start Z0 = dual_start * I; the CSTR's optimal dual is ~1e5
                             # (x0: 0.1 -> 32 iterations, 1 -> 29, 10 -> 24, 100 -> 21, 1e3 -> 23,
                             # 3e3: the far infeasible state no longer detected); pendulum and
                             # spring-mass iteration counts were insensitive to it
    "warm_floor": 1e-6,      # warm start: eigenvalue floor of S relative to each block's largest
    "warm_floor_dual": 1e-5, # ... and of Z (4 CSTR closed loops: 1e-6 / 1e-5 best with warm_gap)
    "warm_gap": 0.3,         # warm start: the next solve starts from this solve's first iterate
                             # with relative gap and primal residual below warm_gap (well
                             # centred), not from its optimum (4 CSTR closed loops, median warm
                             # iterations: optimum 13, 1e-3: 12.5, 0.1: 11, 0.3: 10-11, 1: 12)
    "stall": 3,              # iterations without progress before returning the best iterate
    "verbose": False,
}

_FLOAT_OPTIONS = ("tol_feas", "tol_dual", "tol_gap", "tol_compl", "tol_infeas", "step",
                  "dual_start", "warm_floor", "warm_floor_dual", "warm_gap")


@dataclass
class _Data:
    """Everything the compiled solve needs, built once per form (``_prepare``)."""

    blk: np.ndarray          # (blocks, 4) int64: size k, offset into the N-vectors, offset into
                             # lam, offset into the svec (upper triangle, row by row) vectors
    perm: np.ndarray         # stack index of every internal (block-after-block) entry
    fptr: np.ndarray         # per (block b, unknown i): the nonzeros (fa, fc) with values fv of
    fa: np.ndarray           # F_i on block b, from fptr[b n + i] to fptr[b n + i + 1]
    fc: np.ndarray
    fv: np.ndarray
    c: np.ndarray
    nu: int                  # barrier parameter of the cone: sum of block sizes
    Gs: tuple                # G as CSR (indptr, indices, values): G y in the kernel (1004
                             # nonzeros on the CSTR against 16 000 dense entries to stream)
    GTs: tuple               # G^T as CSR: G^T Z in the kernel
    G_pinv: np.ndarray       # (n, N) pseudo-inverse of G: cold primal start
    fpar: np.ndarray         # the float options in _FLOAT_OPTIONS order
    ipar: np.ndarray         # max_iter, stall
    opts: dict
    ws: np.ndarray           # the kernel's workspace: one solve at a time per backend instance


class IpmBackend(Backend):
    """Primal-dual interior point (self-dual embedding, NT direction, Mehrotra), compiled."""

    name = "ipm"
    modules = ("numba",)
    iteration_budget = True
    _call_max_iter = None        # this solve's iteration cap (solve(max_iter=...)), else None
    supports_warm_start = True

    @classmethod
    def option_names(cls):
        return tuple(DEFAULTS)

    @classmethod
    def jit_kernel(cls):
        return _hsd

    # ------------------------------------------------------------------ setup
    def _prepare(self, form, options):
        opts = dict(DEFAULTS)
        for key, value in options.items():
            if key not in DEFAULTS:
                raise ValueError(f"unknown ipm option {key!r} (known: {sorted(DEFAULTS)})")
            opts[key] = value
        for key in ("max_iter", "stall"):
            if isinstance(opts[key], bool) or not isinstance(opts[key], (int, np.integer)) or opts[key] < 1:
                raise ValueError(f"{key} must be an integer >= 1, got {opts[key]!r}")
            opts[key] = int(opts[key])
        for key in ("tol_feas", "tol_dual", "tol_gap", "tol_compl", "tol_infeas", "dual_start", "warm_floor",
                    "warm_floor_dual", "warm_gap"):
            try:
                opts[key] = float(opts[key])
            except (TypeError, ValueError):
                opts[key] = float("nan")
            if not opts[key] > 0:
                raise ValueError(f"{key} must be a number > 0, got {options.get(key)!r}")
        try:
            opts["step"] = float(opts["step"])
        except (TypeError, ValueError):
            opts["step"] = float("nan")
        if not 0 < opts["step"] < 1:
            raise ValueError(f"step must be a number in (0, 1), got {options.get('step')!r}")
        G = np.asarray(form.G.toarray(), dtype=float)
        n = G.shape[1]
        perm, blk, zoff, loff, soff = [], [], 0, 0, 0
        for k, idx, pos in form.size_groups():
            # pos[b] lists the entries of block b column by column; reshaped in C order each
            # k x k slice is the block's transpose, i.e. the block itself (symmetric, checked)
            F = G[pos].reshape(len(idx), k, k, n)
            if not np.allclose(F, F.transpose(0, 2, 1, 3), rtol=0, atol=1e-12 * max(1.0, np.abs(F).max())):
                raise ValueError("form.G has non-symmetric block columns: not a symmetric SDP")
            perm.append(pos.ravel())
            for _ in idx:
                blk.append((k, zoff, loff, soff))
                zoff += k * k
                loff += k
                soff += k * (k + 1) // 2
        perm = np.concatenate(perm)
        Gd = np.ascontiguousarray(G[perm])
        if np.linalg.matrix_rank(Gd) < n:
            raise ValueError("form.G does not have full column rank: the Schur complement is singular")
        Gd[np.abs(Gd) <= 1e-300] = 0.0
        fptr, fa, fc, fv = [0], [], [], []
        for k, o, _, _ in blk:
            Fb = Gd[o:o + k * k].reshape(k, k, n)
            for i in range(n):
                a, b = np.nonzero(Fb[:, :, i])
                fa.extend(a)
                fc.extend(b)
                fv.extend(Fb[a, b, i])
                fptr.append(len(fa))
        as_i = lambda v: np.ascontiguousarray(v, dtype=np.int64)   # noqa: E731
        as_f = lambda v: np.ascontiguousarray(v, dtype=float)      # noqa: E731
        return _Data(blk=as_i(blk).reshape(-1, 4), perm=as_i(perm),
                     fptr=as_i(fptr), fa=as_i(fa), fc=as_i(fc), fv=as_f(fv),
                     c=as_f(form.c), nu=loff, Gs=_csr(Gd), GTs=_csr(Gd.T),
                     G_pinv=np.ascontiguousarray(np.linalg.pinv(Gd)),
                     fpar=as_f([opts[k] for k in _FLOAT_OPTIONS]),
                     ipar=as_i([opts["max_iter"], opts["stall"]]), opts=opts,
                     ws=np.zeros(_ws_size(n, Gd.shape[0], loff, max(b[0] for b in blk), soff)))

    # ------------------------------------------------------------------ solve
    def _run(self, data, form, h):
        # With warm starts, the first solve of the relaxed form (no rows (13b), used once the
        # state is small) starts from the full form's last solution: the same unknowns, and the
        # dual restricted to the remaining blocks. Saves ~10 of its ~25 cold iterations on a
        # closed loop (benchmarks/README.md).
        if (self.warm_start and self._data_relaxed is not None and data is self._data_relaxed
                and id(data) not in self._last):
            full = self._last.get(id(self._data))
            if full is not None and full[1] is not None:
                self._last[id(data)] = (full[0], np.asarray(full[1])[self.form.relaxed_index])
        raw = super()._run(data, form, h)
        point = raw.info.pop("warm_point", None)
        if point is not None and id(data) in self._last:
            self._last[id(data)] = point
        return raw

    def solve(self, x, *, M_prev=None, max_iter=None):
        """:meth:`Backend.solve`; ``max_iter`` (an integer >= 1) caps this call's iterations
        below the option ``max_iter`` (OnlineMPC's ``deadline`` sets it per step). A solve
        stopped by it returns its best iterate, which the certificate judges as always."""
        if max_iter is None:
            return super().solve(x, M_prev=M_prev)
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
        self._call_max_iter = int(max_iter)
        try:
            return super().solve(x, M_prev=M_prev)
        finally:
            self._call_max_iter = None

    def _solve(self, data, h, warm):
        t0 = time.perf_counter()
        raw = _solve_hsd(data, np.asarray(h, dtype=float), warm, self._call_max_iter)
        raw.solve_time = time.perf_counter() - t0
        return raw


def _csr(A):
    """(indptr, indices, values) of the dense A: the kernel's sparse products (:func:`_spmv`)."""
    A = sp.csr_matrix(A)
    return (np.ascontiguousarray(A.indptr, dtype=np.int64), np.ascontiguousarray(A.indices, dtype=np.int64),
            np.ascontiguousarray(A.data, dtype=float))


def _solve_hsd(data, h, warm, max_iter=None):
    """Run the compiled embedding (:func:`_hsd`) and turn its output into a RawResult;
    ``max_iter``: this solve's iteration cap, if below the option's."""
    n, N = data.c.size, data.perm.size
    hi = np.ascontiguousarray(h[data.perm])
    mode, y0, Z0 = 0, np.zeros(n), np.zeros(N)
    if warm is not None:
        yw, Zw = warm
        if yw is not None and np.shape(yw) == (n,) and np.all(np.isfinite(yw)):
            mode, y0 = 2, np.ascontiguousarray(yw, dtype=float)
            if Zw is not None and np.shape(Zw) == (N,) and np.all(np.isfinite(Zw)):
                mode, Z0 = 1, np.ascontiguousarray(np.asarray(Zw, dtype=float)[data.perm])
    hist = np.full((data.opts["max_iter"] + 1, 13), np.nan)
    ipar = data.ipar
    if max_iter is not None and max_iter < ipar[0]:
        ipar = ipar.copy()
        ipar[0] = max_iter
    (code, it, y, Zi, tau, kappa, hz, yb, Zb, taub, pres, dres, relgap, has_warm, yw, Zw) = _hsd(
        data.blk, data.nu, data.Gs, data.GTs, data.fptr, data.fa, data.fc, data.fv,
        data.c, hi, data.G_pinv, y0, Z0, mode, data.fpar, ipar, hist, data.ws)
    status = _STATUS[code]
    info = {"warm": mode > 0}
    if data.opts["verbose"]:
        for j in range(it + 1):
            p = hist[j]
            print(f"{j:3d} pcost={p[0]:.9g} pres={p[1]:.2e} dres={p[2]:.2e} relgap={p[3]:.2e} "
                  f"compl={p[4]:.2e} tau={p[5]:.2e} kappa={p[6]:.2e}"
                  + (f"  a_aff={p[7]:.3f} sigma={p[8]:.2e} alpha={p[9]:.3f} rot={p[10]:.0f} eigmin={p[11]:.0f} halv={p[12]:.0f}" if np.isfinite(p[9]) else ""))
    if code == _NOTINTERIOR:
        return RawResult(None, None, "failed", status, 0, info=info)
    info.update(iterations=it, pres=pres, dres=dres, relgap=relgap, final_tau=tau, final_kappa=kappa)
    Zs = np.empty(N)
    if code == _PINF:
        Zs[data.perm] = Zi
        return RawResult(y=None, Z=Zs / (-hz), outcome="infeasible", solver_status=status, iterations=it, info=info)
    if code == _DINF:
        return RawResult(y=None, Z=None, outcome="failed", solver_status=status, iterations=it, info=info)
    outcome = "solved" if code == _OPTIMAL else "inaccurate"
    Zs[data.perm] = Zb / taub
    if has_warm:
        Zws = np.empty(N)
        Zws[data.perm] = Zw
        info["warm_point"] = (yw.copy(), Zws)
    return RawResult(y=yb / taub, Z=Zs, outcome=outcome, solver_status=status, iterations=it, info=info)


# ====================================================================== compiled kernels
# Everything below runs inside numba: one call per solve. Blocks are stored one after the
# other in flat vectors (block b: k*k entries from zoff, row-major; the blocks of S, Z and h are
# symmetric, so row- and column-major agree), its NT eigenvalues lam from loff.
_JIT = dict(cache=True, nogil=True, error_model="numpy", fastmath={"reassoc", "contract"})
_EPS = 2.220446049250313e-16
_SQRT2 = 1.4142135623730951

# status codes of _hsd (index into _STATUS)
_MAXIT, _OPTIMAL, _PINF, _DINF, _STALLED, _SINGULAR, _NOTPD, _SMALLSTEP, _NOTINTERIOR = range(9)
_STATUS = ("max iterations", "optimal", "primal infeasible", "dual infeasible", "stalled",
           "singular Schur complement", "Schur complement not positive definite (rounding)",
           "step too small", "initial point not interior")


@njit(**_JIT)
def _spmv(A, x, out):
    """out = A x for A = (indptr, indices, values) in CSR."""
    ptr, idx, val = A
    for r in range(out.size):
        t = 0.0
        for j in range(ptr[r], ptr[r + 1]):
            t += val[j] * x[idx[j]]
        out[r] = t


@njit(**_JIT)
def _svec(blk, X, out):
    """out = svec of the symmetric blocks of X (full storage): upper triangles row by row,
    off-diagonal entries times sqrt 2 (inner products are kept)."""
    for b in range(blk.shape[0]):
        k, o, u = blk[b, 0], blk[b, 1], blk[b, 3]
        for p in range(k):
            out[u] = X[o + p * k + p]
            u += 1
            for q in range(p + 1, k):
                out[u] = _SQRT2 * X[o + p * k + q]
                u += 1


@njit(**_JIT)
def _smat(blk, sv, X):
    """X (full storage, both triangles) from its svec sv: the inverse of :func:`_svec`."""
    r = 1.0 / _SQRT2
    for b in range(blk.shape[0]):
        k, o, u = blk[b, 0], blk[b, 1], blk[b, 3]
        for p in range(k):
            X[o + p * k + p] = sv[u]
            u += 1
            for q in range(p + 1, k):
                t = r * sv[u]
                X[o + p * k + q] = t
                X[o + q * k + p] = t
                u += 1


@njit(**_JIT)
def _chol(A, L, k):
    """Lower Cholesky factor of the k x k A (lower triangle read) into L; False if not PD."""
    for j in range(k):
        d = A[j, j]
        for p in range(j):
            d -= L[j, p] * L[j, p]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, k):
            t = A[i, j]
            for p in range(j):
                t -= L[i, p] * L[j, p]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(**_JIT)
def _eig(A, V, d, e, k):
    """Eigenvalues d and eigenvectors (columns of V) of the symmetric k x k A.

    EISPACK's tred2/tql2 as transcribed in JAMA (Householder tridiagonalisation, implicit QL);
    on 12 x 12 matrices ~10 us here against ~22 us for LAPACK's dsyevd called from numba.
    """
    for i in range(k):
        for j in range(k):
            V[i, j] = A[i, j]
    if k == 1:
        d[0] = A[0, 0]
        V[0, 0] = 1.0
        return
    for j in range(k):
        d[j] = V[k - 1, j]
    for i in range(k - 1, 0, -1):
        scale = 0.0
        h = 0.0
        for kk in range(i):
            scale += abs(d[kk])
        if scale == 0.0:
            e[i] = d[i - 1]
            for j in range(i):
                d[j] = V[i - 1, j]
                V[i, j] = 0.0
                V[j, i] = 0.0
        else:
            for kk in range(i):
                d[kk] /= scale
                h += d[kk] * d[kk]
            f = d[i - 1]
            g = np.sqrt(h)
            if f > 0:
                g = -g
            e[i] = scale * g
            h = h - f * g
            d[i - 1] = f - g
            for j in range(i):
                e[j] = 0.0
            for j in range(i):
                f = d[j]
                V[j, i] = f
                g = e[j] + V[j, j] * f
                for kk in range(j + 1, i):
                    g += V[kk, j] * d[kk]
                    e[kk] += V[kk, j] * f
                e[j] = g
            f = 0.0
            for j in range(i):
                e[j] /= h
                f += e[j] * d[j]
            hh = f / (h + h)
            for j in range(i):
                e[j] -= hh * d[j]
            for j in range(i):
                f = d[j]
                g = e[j]
                for kk in range(j, i):
                    V[kk, j] -= (f * e[kk] + g * d[kk])
                d[j] = V[i - 1, j]
                V[i, j] = 0.0
        d[i] = h
    for i in range(k - 1):
        V[k - 1, i] = V[i, i]
        V[i, i] = 1.0
        h = d[i + 1]
        if h != 0.0:
            for kk in range(i + 1):
                d[kk] = V[kk, i + 1] / h
            for j in range(i + 1):
                g = 0.0
                for kk in range(i + 1):
                    g += V[kk, i + 1] * V[kk, j]
                for kk in range(i + 1):
                    V[kk, j] -= g * d[kk]
        for kk in range(i + 1):
            V[kk, i + 1] = 0.0
    for j in range(k):
        d[j] = V[k - 1, j]
        V[k - 1, j] = 0.0
    V[k - 1, k - 1] = 1.0
    e[0] = 0.0
    # tql2 on the transpose (eigenvectors as rows: the rotations run along contiguous rows)
    for i in range(k):
        for j in range(i + 1, k):
            t = V[i, j]
            V[i, j] = V[j, i]
            V[j, i] = t
    for i in range(1, k):
        e[i - 1] = e[i]
    e[k - 1] = 0.0
    f = 0.0
    tst1 = 0.0
    for l in range(k):
        tst1 = max(tst1, abs(d[l]) + abs(e[l]))
        m = l
        while m < k:
            if abs(e[m]) <= _EPS * tst1:
                break
            m += 1
        if m > l:
            for _it in range(60):
                g = d[l]
                p = (d[l + 1] - g) / (2.0 * e[l])
                r = np.sqrt(p * p + 1.0)
                if p < 0:
                    r = -r
                d[l] = e[l] / (p + r)
                d[l + 1] = e[l] * (p + r)
                dl1 = d[l + 1]
                h = g - d[l]
                for i in range(l + 2, k):
                    d[i] -= h
                f = f + h
                p = d[m]
                c = 1.0
                c2 = c
                c3 = c
                el1 = e[l + 1]
                s = 0.0
                s2 = 0.0
                for i in range(m - 1, l - 1, -1):
                    c3 = c2
                    c2 = c
                    s2 = s
                    g = c * e[i]
                    h = c * p
                    r = np.sqrt(p * p + e[i] * e[i])
                    e[i + 1] = s * r
                    s = e[i] / r
                    c = p / r
                    p = c * d[i] - s * g
                    d[i + 1] = h + s * (c * g + s * d[i])
                    for kk in range(k):
                        h = V[i + 1, kk]
                        V[i + 1, kk] = s * V[i, kk] + c * h
                        V[i, kk] = c * V[i, kk] - s * h
                p = -s * s2 * c3 * el1 * e[l] / dl1
                e[l] = s * p
                d[l] = c * p
                if not abs(e[l]) > _EPS * tst1:
                    break
        d[l] = d[l] + f
        e[l] = 0.0
    for i in range(k):
        for j in range(i + 1, k):
            t = V[i, j]
            V[i, j] = V[j, i]
            V[j, i] = t


@njit(**_JIT)
def _nt(L1, L2, k, lam, Ti, A, C, V, BT, d, e):
    """NT scaling of the pair S = L1 L1^T, Z = L2 L2^T (lower Cholesky factors).

    With L2^T L1 = U diag(lam) V^T: Ti = lam^-1/2 U^T L2^T satisfies Ti S Ti^T =
    Ti^-T Z Ti^-1 = diag(lam) (CVXOPT's construction). The SVD is computed as the eigenvectors
    V of (L2^T L1)^T (L2^T L1), then one-sided Jacobi sweeps on the columns of L2^T L1 V until
    they are orthogonal to rounding: the squaring costs accuracy in the small singular values,
    the sweeps restore it (rotations are rare: the columns start nearly orthogonal). Returns
    the number of rotations, or -1 if a singular value is zero. A, C, V, BT are k x k scratch.

    (Loops in the "axpy" order, innermost along contiguous rows: ~2.5x faster than the dot
    order on 12 x 12 matrices here, and faster than BLAS calls at this size.)
    """
    for p in range(k):                      # A = L2^T L1 (both lower triangular)
        for q in range(k):
            A[p, q] = 0.0
    for r in range(k):
        for p in range(r + 1):
            a = L2[r, p]
            for q in range(r + 1):
                A[p, q] += a * L1[r, q]
    for p in range(k):                      # C = A^T A
        for q in range(k):
            C[p, q] = 0.0
    for r in range(k):
        for p in range(k):
            a = A[r, p]
            for q in range(k):
                C[p, q] += a * A[r, q]
    _eig(C, V, d, e, k)
    for p in range(k):                      # C <- A^T (rows: the columns of A)
        for q in range(k):
            C[p, q] = A[q, p]
    for i in range(k):                      # BT[i] = (A v_i)^T; V^T into A (rows v_i)
        for p in range(k):
            BT[i, p] = 0.0
        for q in range(k):
            a = V[q, i]
            for p in range(k):
                BT[i, p] += a * C[q, p]
    for i in range(k):
        for q in range(k):
            A[i, q] = V[q, i]
    for i in range(k):
        t = 0.0
        for p in range(k):
            t += BT[i, p] * BT[i, p]
        d[i] = t
    nrot = 0
    for _sweep in range(30):
        rotated = False
        for i in range(k - 1):
            for j in range(i + 1, k):
                g = 0.0
                for p in range(k):
                    g += BT[i, p] * BT[j, p]
                if abs(g) <= 1e-15 * np.sqrt(d[i] * d[j]):
                    continue
                rotated = True
                nrot += 1
                zeta = (d[j] - d[i]) / (2.0 * g)
                t = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / np.sqrt(1.0 + t * t)
                sn = cs * t
                di = 0.0
                dj = 0.0
                for p in range(k):
                    bi, bj = BT[i, p], BT[j, p]
                    bi2 = cs * bi - sn * bj
                    bj2 = sn * bi + cs * bj
                    BT[i, p] = bi2
                    BT[j, p] = bj2
                    di += bi2 * bi2
                    dj += bj2 * bj2
                    vi, vj = A[i, p], A[j, p]
                    A[i, p] = cs * vi - sn * vj
                    A[j, p] = sn * vi + cs * vj
                d[i] = di
                d[j] = dj
        if not rotated:
            break
    for p in range(k):                      # C <- L2^T
        for q in range(k):
            C[p, q] = L2[q, p]
    for i in range(k):
        lam[i] = np.sqrt(d[i])
        if not lam[i] > 0.0:
            return -1
        f = 1.0 / (lam[i] * np.sqrt(lam[i]))    # U = BT^T / lam, times lam^-1/2
        for p in range(k):
            Ti[i, p] = 0.0
        for r in range(k):
            b = f * BT[i, r]
            for p in range(r, k):
                Ti[i, p] += b * C[r, p]
    return nrot


@njit(**_JIT)
def _matmul(A, B, out, k):
    """out = A B (k x k)."""
    for p in range(k):
        for q in range(k):
            out[p, q] = 0.0
        for r in range(k):
            a = A[p, r]
            for q in range(k):
                out[p, q] += a * B[r, q]


@njit(**_JIT)
def _congruence(A, X, out, tmp, k):
    """out = A X A^T for a symmetric X: tmp = A X, then only the upper triangle of tmp A^T
    (rows of tmp against rows of A, both contiguous), mirrored: exactly symmetric, 3/4 of the
    two full products."""
    _matmul(A, X, tmp, k)
    for p in range(k):
        for q in range(p, k):
            t = 0.0
            for r in range(k):
                t += tmp[p, r] * A[q, r]
            out[p, q] = t
            out[q, p] = t


@njit(**_JIT)
def _gram(A, c, out, k):
    """out = c A A^T (the congruence of c I)."""
    for p in range(k):
        for q in range(p, k):
            t = 0.0
            for r in range(k):
                t += A[p, r] * A[q, r]
            out[p, q] = c * t
            out[q, p] = c * t


@njit(**_JIT)
def _multiple_of_identity(X, k):
    """(True, c) if the k x k X is c I, else (False, 0)."""
    c = X[0, 0]
    for p in range(k):
        for q in range(k):
            if X[p, q] != (c if p == q else 0.0):
                return False, 0.0
    return True, c


@njit(**_JIT)
def _identity_multiples(blk, hi, out):
    """out[b] = c where block b of h is c I, else NaN: once per solve (h is fixed in a solve)."""
    for b in range(blk.shape[0]):
        k, o = blk[b, 0], blk[b, 1]
        iso, c = _multiple_of_identity(hi[o:o + k * k].reshape((k, k)), k)
        out[b] = c if iso else np.nan


@njit(**_JIT)
def _eig_bounds(A, W, d, e, v, w, k):
    """(smallest, largest) eigenvalue of the symmetric k x k A (tridiagonalisation without
    vectors, then bisection on Sturm counts to 1e-12 of the Gershgorin interval)."""
    _tridiag(A, W, d, e, v, w, k)
    return _sturm(d, e, k, 0), _sturm(d, e, k, 1)


@njit(**_JIT)
def _eigmin(A, W, d, e, v, w, k):
    """Smallest eigenvalue of the symmetric k x k A (as :func:`_eig_bounds`)."""
    _tridiag(A, W, d, e, v, w, k)
    return _sturm(d, e, k, 0)


@njit(**_JIT)
def _tridiag(A, W, d, e, v, w, k):
    """Householder tridiagonalisation of the symmetric A (copied to W): diagonal d,
    subdiagonal e[0..k-2]; no vectors."""
    for i in range(k):
        for j in range(k):
            W[i, j] = A[i, j]
    for j in range(k - 2):
        d[j] = W[j, j]
        nrm = 0.0
        for i in range(j + 1, k):
            nrm += W[i, j] * W[i, j]
        nrm = np.sqrt(nrm)
        if nrm == 0.0:
            e[j] = 0.0
            continue
        x0 = W[j + 1, j]
        alpha = -nrm if x0 > 0 else nrm
        e[j] = alpha
        for i in range(j + 1, k):
            v[i] = W[i, j]
        v[j + 1] = x0 - alpha
        beta = 1.0 / (alpha * alpha - alpha * x0)
        for l in range(j + 1, k):
            w[l] = 0.0
        for i in range(j + 1, k):
            a = v[i]
            for l in range(j + 1, k):
                w[l] += a * W[i, l]
        pv = 0.0
        for i in range(j + 1, k):
            w[i] *= beta
            pv += w[i] * v[i]
        K = 0.5 * beta * pv
        for i in range(j + 1, k):
            w[i] -= K * v[i]
        for i in range(j + 1, k):
            vi, wi = v[i], w[i]
            for l in range(j + 1, k):
                W[i, l] -= vi * w[l] + wi * v[l]
    if k >= 2:
        d[k - 2] = W[k - 2, k - 2]
        e[k - 2] = W[k - 1, k - 2]
    d[k - 1] = W[k - 1, k - 1]


@njit(**_JIT)
def _sturm(d, e, k, top):
    """Smallest (top = 0) or largest (top = 1) eigenvalue of the tridiagonal (d, e)."""
    lo = d[0]
    hi = d[0]
    for i in range(k):
        r = 0.0
        if i > 0:
            r += abs(e[i - 1])
        if i < k - 1:
            r += abs(e[i])
        lo = min(lo, d[i] - r)
        hi = max(hi, d[i] + r)
    span = max(hi - lo, 1e-300)
    tiny = _EPS * span
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        # count of eigenvalues below mid (Sturm sequence of the LDL^T pivots)
        q = d[0] - mid
        cnt = 1 if q < 0 else 0
        if top == 1 or cnt == 0:
            for i in range(1, k):
                if q == 0.0:
                    q = tiny
                q = d[i] - mid - e[i - 1] * e[i - 1] / q
                if q < 0:
                    cnt += 1
                    if top == 0:
                        break
        if (top == 0 and cnt >= 1) or (top == 1 and cnt == k):
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-12 * span:
            break
    return lo if top == 0 else hi


@njit(**_JIT)
def _floor_block(X, rel, Wk, wv, k):
    """X (k x k, symmetric) with its eigenvalues raised to >= rel * max(1, max |eigenvalue|).

    First a Cholesky test of X - rel max(1, ||X||_F) I (||X||_F >= max |eigenvalue|): when it
    passes the smallest eigenvalue is above the floor and nothing changes (~0.5 us on a 12 x 12
    block against ~3.5 us for the eigenvalue bounds; the usual case of a warm start's dual).
    Else from the extreme eigenvalues: nothing to do when the smallest is above the floor; a
    shift of the diagonal when it is above -floor (the large eigenvalues then move by less than
    2 floor, the same result to that accuracy); the eigen-decomposition only below that.
    """
    W = Wk[0]
    fro = 0.0
    for p in range(k):
        for q in range(k):
            fro += X[p, q] * X[p, q]
    shift = rel * max(1.0, np.sqrt(fro))
    for p in range(k):
        for q in range(p + 1):
            W[p, q] = X[p, q]
        W[p, p] -= shift
    if _chol(W, Wk[1], k):
        return
    lmin, lmax = _eig_bounds(X, Wk[0], wv[0], wv[1], wv[2], wv[3], k)
    top = max(1.0, max(abs(lmin), abs(lmax)))
    if lmin >= rel * top:
        return
    if lmin >= -rel * top:
        for p in range(k):
            X[p, p] += rel * top - lmin
        return
    V, d = Wk[1], wv[0]
    _eig(X, V, d, wv[1], k)
    top = 1.0
    for i in range(k):
        top = max(top, abs(d[i]))
    for i in range(k):
        d[i] = max(d[i], rel * top)
    for p in range(k):
        for q in range(p, k):
            t = 0.0
            for i in range(k):
                t += V[p, i] * d[i] * V[q, i]
            X[p, q] = t
            X[q, p] = t


@njit(**_JIT)
def _cho_solve(Lm, dm, b, x, n):
    """x = M^-1 b with M = diag(dm) Lm Lm^T diag(dm)."""
    for i in range(n):
        t = b[i] / dm[i]
        for j in range(i):
            t -= Lm[i, j] * x[j]
        x[i] = t / Lm[i, i]
    for i in range(n - 1, -1, -1):
        t = x[i]
        for j in range(i + 1, n):
            t -= Lm[j, i] * x[j]
        x[i] = t / Lm[i, i]
    for i in range(n):
        x[i] /= dm[i]


@njit(**_JIT)
def _lin_solve(Bm, blk, s1, s2, Lm, dm, hh, cmg, v, den, inv_lsum, tau, kappa, r1, r2h, r3, rc, rt,
               D, Dr, tmpn, u, dy, Sh, Zh):
    """The linearised embedding, solved for (dy, Shat, Zhat) (returns dtau, dkappa):

    G^T dZ - c dtau = r1,  dS - G dy - h dtau = r2,  dkappa + c^T dy + <h, dZ> = r3,
    lam o (Shat + Zhat) = rc,  kappa dtau + tau dkappa = rt   (o: symmetrised product),
    with r2h = R^-1 r2 R^-T, dS = R Shat R^T, dZ = R^-T Zhat R^-1. Eliminating Shat, Zhat
    and dkappa leaves M dy + (g + c) dtau = b1, (c - g)^T dy - (h_W + kappa/tau) dtau = b2.
    """
    n = dy.size
    hd = 0.0
    for j in range(D.size):
        D[j] = rc[j] * inv_lsum[j]
        Dr[j] = D[j] - r2h[j]
        hd += hh[j] * Dr[j]
    _svec(blk, Dr, s1)
    tmpn[:] = np.dot(Bm, s1)
    for i in range(n):
        tmpn[i] -= r1[i]
    _cho_solve(Lm, dm, tmpn, u, n)
    b2 = r3 - rt / tau - hd
    cu = 0.0
    for i in range(n):
        cu += cmg[i] * u[i]
    dtau = (cu - b2) / den
    for i in range(n):
        dy[i] = u[i] - v[i] * dtau
    s2[:] = np.dot(dy, Bm)
    _smat(blk, s2, Sh)
    for j in range(D.size):
        Sh[j] += hh[j] * dtau + r2h[j]
        Zh[j] = D[j] - Sh[j]
    return dtau, (rt - kappa * dtau) / tau


@njit(**_JIT)
def _step_length(blk, Sh, Zh, inv_sqrt, dtau, dkap, tau, kappa, cap, Wk, wv, cnt):
    """Largest alpha <= cap keeping lam + alpha Shat, lam + alpha Zhat PD and tau, kappa >= 0.

    Per block, a Cholesky test of I + a lam^-1/2 (.) lam^-1/2 at the current bound a (~0.5 us
    on a 12 x 12 block); only blocks that fail it get their smallest eigenvalue computed
    (~3 us), which gives the exact bound a = -1 / lambda_min.
    """
    a = cap
    if dtau < 0:
        a = min(a, -tau / dtau)
    if dkap < 0:
        a = min(a, -kappa / dkap)
    W, L, X = Wk[0], Wk[1], Wk[2]
    for b in range(blk.shape[0]):
        k, o = blk[b, 0], blk[b, 1]
        for which in range(2):
            src = Sh if which == 0 else Zh
            for p in range(k):
                for q in range(p + 1):
                    j = o + p * k + q
                    W[p, q] = a * src[j] * inv_sqrt[j]
                W[p, p] += 1.0
            if not _chol(W, L, k):
                for p in range(k):
                    for q in range(k):
                        j = o + p * k + q
                        X[p, q] = src[j] * inv_sqrt[j]
                lmin = _eigmin(X, W, wv[0], wv[1], wv[2], wv[3], k)
                cnt[1] += 1
                if lmin < 0:
                    a = min(a, -1.0 / lmin)
    return a


@njit(**_JIT)
def _start(blk, nu, Gs, hi, Gpinv, y0, Z0, mode, dual_start, warm_floor, warm_floor_dual,
           eye, y, S, Z, Wk, wv):
    """Initial (y, S, Z) in place; returns (tau, kappa).

    Cold (mode 0): the least-squares primal point y0 = argmin ||h + G y|| shifted into the cone
    (as CVXOPT's conelp) and Z0 = dual_start * I. The embedding reduces all residuals at one
    rate, so the dual one converges last (the certificate's dual repair removes what is left),
    and the value of dual_start only trades iterations (see DEFAULTS).
    Warm (mode 1, 2): y0 and Z0 (mode 2: Z0 = dual_start * I), eigenvalues floored.
    """
    nb = blk.shape[0]
    N = hi.size
    if mode == 0:
        y[:] = -np.dot(Gpinv, hi)
    else:
        y[:] = y0
    _spmv(Gs, y, S)
    smax = 1.0
    for j in range(N):
        S[j] += hi[j]
        smax = max(smax, abs(S[j]))
    if mode == 0:
        lmin = np.inf
        for b in range(nb):
            k, o = blk[b, 0], blk[b, 1]
            lmin = min(lmin, _eigmin(S[o:o + k * k].reshape((k, k)), Wk[0], wv[0], wv[1], wv[2], wv[3], k))
        # CVXOPT's initial-point rule: if S is not comfortably PD, add (1 - lambda_min) I
        if lmin <= 1e-8 * smax:
            for j in range(N):
                S[j] += (1.0 - lmin) * eye[j]
    else:
        for b in range(nb):
            k, o = blk[b, 0], blk[b, 1]
            _floor_block(S[o:o + k * k].reshape((k, k)), warm_floor, Wk, wv, k)
    if mode == 1:
        Z[:] = Z0
        for b in range(nb):
            k, o = blk[b, 0], blk[b, 1]
            _floor_block(Z[o:o + k * k].reshape((k, k)), warm_floor_dual, Wk, wv, k)
    else:
        for j in range(N):
            Z[j] = dual_start * eye[j]
    if mode == 0:
        return 1.0, 1.0
    return 1.0, max(np.dot(S, Z) / nu, 1e-12)


@njit(**_JIT)
def _init_scaling(blk, S, Z, lam, Ri, Wk, wv):
    """NT scaling of the start point from the Cholesky factors of S and Z; False if either
    is not positive definite."""
    L1, L2, T = Wk[0], Wk[1], Wk[2]
    for b in range(blk.shape[0]):
        k, o, lo = blk[b, 0], blk[b, 1], blk[b, 2]
        if not (_chol(S[o:o + k * k].reshape((k, k)), L1, k) and _chol(Z[o:o + k * k].reshape((k, k)), L2, k)):
            return False
        if _nt(L1, L2, k, wv[0], T, Wk[3], Wk[4], Wk[5], Wk[6], wv[1], wv[2]) < 0:
            return False
        for p in range(k):
            lam[lo + p] = wv[0][p]
            for q in range(k):
                Ri[o + p * k + q] = T[p, q]
    return True


@njit(**_JIT)
def _schur(blk, fptr, fa, fc, fv, Ri, RiT, ybuf, act, Bm, M, Lm, dm):
    """Bm = [svec P_i] (n x Ns), P_i = R^-1 F_i R^-T, and the Jacobi-scaled Cholesky factor
    (Lm, dm) of M = Bm Bm^T = [<P_i, P_j>]. Returns 0, or _SINGULAR / _NOTPD.

    svec: the upper triangle row by row, off-diagonal entries times sqrt 2, so that
    svec(X) . svec(Y) = <X, Y> (:func:`_svec`): half the length of the full blocks for the
    largest product of an iteration (B B^T) and the Newton solves' B products.

    Per block: Y = [F_i R^-T] for the unknowns active on the block, accumulated from the
    sparse F_i along contiguous rows of R^-T, then P_i = R^-1 (F_i R^-T) for all of them in one
    BLAS call; M = Bm Bm^T by BLAS.
    """
    n = M.shape[0]
    for b in range(blk.shape[0]):
        k, o = blk[b, 0], blk[b, 1]
        kk = k * k
        Rib = Ri[o:o + kk].reshape((k, k))
        rt = RiT[o:o + kk].reshape((k, k))
        for p in range(k):
            for q in range(k):
                rt[p, q] = Rib[q, p]
        nact = 0
        for i in range(n):
            if fptr[b * n + i] != fptr[b * n + i + 1]:
                act[nact] = i
                nact += 1
        if nact == 0:
            continue
        w = nact * k
        Y = ybuf[:k * w].reshape((k, w))        # Y[c, t k + p] = (F_t R^-T)[c, p]
        for c_ in range(k):
            for r in range(w):
                Y[c_, r] = 0.0
        for t in range(nact):
            i = act[t]
            base = t * k
            for jj in range(fptr[b * n + i], fptr[b * n + i + 1]):
                a_, c_, val = fa[jj], fc[jj], fv[jj]
                for p in range(k):
                    Y[c_, base + p] += val * rt[a_, p]
        Q = np.dot(Rib, Y)                        # Q[p, t k + q] = P_t[p, q]
        so = blk[b, 3]
        for t in range(nact):
            i = act[t]
            u = so
            for p in range(k):
                Bm[i, u] = Q[p, t * k + p]
                u += 1
                for q in range(p + 1, k):
                    Bm[i, u] = _SQRT2 * Q[p, t * k + q]
                    u += 1
    M[:, :] = np.dot(Bm, Bm.T)
    # Jacobi scaling before Cholesky keeps the pivots in range
    for i in range(n):
        if not (M[i, i] > 0.0 and M[i, i] < np.inf):
            return _SINGULAR
        dm[i] = np.sqrt(M[i, i])
    for i in range(n):
        for j in range(n):
            if not abs(M[i, j]) < np.inf:
                return _SINGULAR
            M[i, j] /= dm[i] * dm[j]
    if not _chol(M, Lm, n):
        return _NOTPD
    return 0


@njit(**_JIT)
def _scaled(blk, Ri, lam, hi, hiso, rp, hh, rph, lam2, inv_lsum, inv_sqrt, W):
    """h and the primal residual in the scaled space, and the elementwise factors of lam.
    hiso[b] = c where block b of h is c I (:func:`_identity_multiples`), else NaN."""
    for b in range(blk.shape[0]):
        k, o, lo = blk[b, 0], blk[b, 1], blk[b, 2]
        kk = k * k
        Rib = Ri[o:o + kk].reshape((k, k))
        if hiso[b] == hiso[b]:      # h = -margin I on (13c), (13d): R^-1 h R^-T = -margin R^-1 R^-T
            _gram(Rib, hiso[b], hh[o:o + kk].reshape((k, k)), k)
        else:
            _congruence(Rib, hi[o:o + kk].reshape((k, k)), hh[o:o + kk].reshape((k, k)), W, k)
        _congruence(Rib, rp[o:o + kk].reshape((k, k)), rph[o:o + kk].reshape((k, k)), W, k)
        isq = W[1]                          # lam^-1/2 (W is kmax x kmax scratch)
        for p in range(k):
            isq[p] = 1.0 / np.sqrt(lam[lo + p])
        for p in range(k):
            lp = lam[lo + p]
            lam2[o + p * k + p] = lp * lp
            for q in range(k):
                inv_lsum[o + p * k + q] = 2.0 / (lp + lam[lo + q])
                inv_sqrt[o + p * k + q] = isq[p] * isq[q]


@njit(**_JIT)
def _second_order(blk, Sh, Zh, rc):
    """rc = -sym(Shat Zhat) per block (Mehrotra's second-order term)."""
    for b in range(blk.shape[0]):
        k, o = blk[b, 0], blk[b, 1]
        rcb = rc[o:o + k * k].reshape((k, k))
        _matmul(Sh[o:o + k * k].reshape((k, k)), Zh[o:o + k * k].reshape((k, k)), rcb, k)
        for p in range(k):
            for q in range(p, k):
                t = -0.5 * (rcb[p, q] + rcb[q, p])
                rcb[p, q] = t
                rcb[q, p] = t


@njit(**_JIT)
def _update_scaling(blk, alpha, lam, Sh, Zh, Ri, lam_new, Ri_new, Wk, wv, cnt):
    """The NT scaling after a step alpha, in the scaled space: lam + alpha Shat = L1 L1^T,
    lam + alpha Zhat = L2 L2^T, and the NT scaling T of that pair composes with the current
    one (R^-1 <- T^-1 R^-1). Halves alpha when rounding puts the step on the boundary; returns
    the alpha taken (0 if twenty halvings did not help)."""
    W1, W2, L1, L2, T = Wk[0], Wk[1], Wk[2], Wk[3], Wk[4]
    for _try in range(20):
        ok = True
        for b in range(blk.shape[0]):
            k, o, lo = blk[b, 0], blk[b, 1], blk[b, 2]
            for p in range(k):
                for q in range(p + 1):
                    W1[p, q] = alpha * Sh[o + p * k + q]
                    W2[p, q] = alpha * Zh[o + p * k + q]
                W1[p, p] += lam[lo + p]
                W2[p, p] += lam[lo + p]
            if not (_chol(W1, L1, k) and _chol(W2, L2, k)):
                ok = False
                break
            nrot = _nt(L1, L2, k, wv[0], T, W1, W2, Wk[5], Wk[6], wv[1], wv[2])
            if nrot < 0:
                ok = False
                break
            cnt[0] += nrot
            for p in range(k):
                lam_new[lo + p] = wv[0][p]
            _matmul(T, Ri[o:o + k * k].reshape((k, k)), Ri_new[o:o + k * k].reshape((k, k)), k)
        if ok:
            return alpha
        alpha *= 0.5
        cnt[2] += 1
    return 0.0


def _ws_size(n, N, nu, kmax, Ns):
    """Length of the float workspace of :func:`_hsd` (carved there in the same order; Ns: the
    length of the svec vectors, sum of k (k + 1) / 2)."""
    return (8 * kmax * kmax + 4 * kmax + n * Ns + n * kmax * kmax + 2 * n * n + 2 * nu + 13 * n
            + 24 * N + 3 * Ns)


def _workspace_views(data):
    """Named views into ``data.ws`` in :func:`_hsd`'s layout (for profiling on a real iterate:
    after a solve stopped at iteration j the workspace holds that iterate's state)."""
    blk = data.blk
    n, N, nu, kmax = data.c.size, data.perm.size, data.nu, int(blk[:, 0].max())
    Ns = int((blk[:, 0] * (blk[:, 0] + 1) // 2).sum())
    sizes = [("Wk", (8, kmax, kmax)), ("wv", (4, kmax)), ("Bm", (n, Ns)), ("ybuf", (n * kmax * kmax,)),
             ("M", (n, n)), ("Lm", (n, n)), ("lam", (nu,)), ("lam_new", (nu,)), ("vn", (13, n)), ("vN", (24, N)),
             ("vS", (3, Ns))]
    out, o = {}, 0
    for name, shape in sizes:
        size = int(np.prod(shape))
        out[name] = data.ws[o:o + size].reshape(shape)
        o += size
    assert o == data.ws.size
    for i, name in enumerate("dm y yb yw GtZ rd cmg v tmpn u dy dy2 r1".split()):
        out[name] = out["vn"][i]
    for i, name in enumerate("RiT Ri Ri_new eye S Z Zb Zw rp hh rph lam2 inv_lsum inv_sqrt D Dr "
                             "Sh Zh Sh2 Zh2 rc r2 r2h dZ".split()):
        out[name] = out["vN"][i]
    for i, name in enumerate("hs s1 s2".split()):
        out[name] = out["vS"][i]
    return out


@njit(**_JIT)
def _hsd(blk, nu, Gs, GTs, fptr, fa, fc, fv, c, hi, Gpinv, y0, Z0, mode, fpar, ipar, hist, ws):
    """The homogeneous self-dual embedding, start to finish (see the module docstring).

    mode 0: cold start; 1: warm from (y0, Z0); 2: warm from y0 with a cold dual.
    Returns (status, iterations, y, Z, tau, kappa, <h, Z>, the best iterate y_b, Z_b, tau_b
    with its pres, dres, relgap, and the warm point for the next solve: has_warm, y_w, Z_w).
    hist[it] records pcost, pres, dres, relgap, compl, tau, kappa, a_aff, sigma, alpha and the
    counts of Jacobi rotations, exact eigenvalue bounds and step halvings. ws: the workspace
    (:func:`_ws_size`); the arrays returned are views into it.
    """
    tol_feas, tol_dual, tol_gap, tol_compl, tol_infeas = fpar[0], fpar[1], fpar[2], fpar[3], fpar[4]
    step, dual_start, warm_floor, warm_floor_dual, warm_gap = fpar[5], fpar[6], fpar[7], fpar[8], fpar[9]
    max_iter, stall = ipar[0], ipar[1]
    nb = blk.shape[0]
    n = c.size
    N = hi.size
    kmax = 1
    Ns = 0
    for b in range(nb):
        kmax = max(kmax, blk[b, 0])
        Ns += blk[b, 0] * (blk[b, 0] + 1) // 2
    # workspace: views into ws (allocated once per form by _prepare, see _ws_size): inactive
    # entries of Bm and the off-diagonal entries of lam2 and eye stay zero from its allocation
    o_ = 0
    Wk = ws[o_:o_ + 8 * kmax * kmax].reshape((8, kmax, kmax))
    o_ += 8 * kmax * kmax
    wv = ws[o_:o_ + 4 * kmax].reshape((4, kmax))
    o_ += 4 * kmax
    Bm = ws[o_:o_ + n * Ns].reshape((n, Ns))
    o_ += n * Ns
    ybuf = ws[o_:o_ + n * kmax * kmax]
    o_ += n * kmax * kmax
    M = ws[o_:o_ + n * n].reshape((n, n))
    o_ += n * n
    Lm = ws[o_:o_ + n * n].reshape((n, n))
    o_ += n * n
    lam = ws[o_:o_ + nu]
    o_ += nu
    lam_new = ws[o_:o_ + nu]
    o_ += nu
    vn = ws[o_:o_ + 13 * n].reshape((13, n))
    o_ += 13 * n
    vN = ws[o_:o_ + 24 * N].reshape((24, N))
    o_ += 24 * N
    vS = ws[o_:o_ + 3 * Ns].reshape((3, Ns))
    o_ += 3 * Ns
    hs, s1, s2 = vS[0], vS[1], vS[2]
    dm, y, yb, yw, GtZ, rd, cmg, v, tmpn, u, dy, dy2, r1 = (vn[0], vn[1], vn[2], vn[3], vn[4], vn[5],
                                                           vn[6], vn[7], vn[8], vn[9], vn[10], vn[11], vn[12])
    RiT, Ri, Ri_new, eye, S, Z, Zb, Zw = vN[0], vN[1], vN[2], vN[3], vN[4], vN[5], vN[6], vN[7]
    rp, hh, rph, lam2, inv_lsum, inv_sqrt, D, Dr = vN[8], vN[9], vN[10], vN[11], vN[12], vN[13], vN[14], vN[15]
    Sh, Zh, Sh2, Zh2, rc, r2, r2h, dZ = vN[16], vN[17], vN[18], vN[19], vN[20], vN[21], vN[22], vN[23]
    act = np.empty(n, dtype=np.int64)
    cnt = np.zeros(3, dtype=np.int64)
    hiso = np.empty(nb)
    _identity_multiples(blk, hi, hiso)
    for b in range(nb):
        k, o = blk[b, 0], blk[b, 1]
        for p in range(k):
            eye[o + p * k + p] = 1.0
    hscale = 1.0
    for j in range(N):
        hscale = max(hscale, abs(hi[j]))
    cscale = 1.0
    for i in range(n):
        cscale = max(cscale, abs(c[i]))
    tau, kappa = _start(blk, nu, Gs, hi, Gpinv, y0, Z0, mode, dual_start, warm_floor,
                        warm_floor_dual, eye, y, S, Z, Wk, wv)
    if not _init_scaling(blk, S, Z, lam, Ri, Wk, wv):
        return (_NOTINTERIOR, 0, y, Z, tau, kappa, 0.0, y, Z, tau, np.inf, np.inf, np.inf, False, y, Z)

    yb[:] = y
    Zb[:] = Z
    has_warm = False
    taub, pres_b, dres_b, relgap_b = tau, np.inf, np.inf, np.inf
    best_merit = np.inf
    since_best = 0
    status = _MAXIT
    hz = 0.0
    it = 0
    while True:
        # ------------------------------------------------------ residuals, stopping
        _spmv(Gs, y, rp)
        pr_inf = 0.0          # ||S - G y||_inf, for the dual infeasibility test
        pres = 0.0
        for j in range(N):
            pr_inf = max(pr_inf, abs(S[j] - rp[j]))
            rp[j] = S[j] - rp[j] - hi[j] * tau
            pres = max(pres, abs(rp[j]))
        _spmv(GTs, Z, GtZ)
        dres = 0.0
        gz_inf = 0.0
        for i in range(n):
            rd[i] = GtZ[i] - c[i] * tau
            dres = max(dres, abs(rd[i]))
            gz_inf = max(gz_inf, abs(GtZ[i]))
        cy = np.dot(c, y)
        hz = np.dot(hi, Z)
        rg = kappa + cy + hz
        sz = np.dot(S, Z)
        mu = (sz + tau * kappa) / (nu + 1)
        pcost = cy / tau
        pres = pres / tau / hscale
        dres = dres / tau / cscale
        relgap = abs(cy + hz) / tau / max(1.0, abs(pcost))
        compl = sz / (tau * tau) / max(1.0, abs(pcost))
        merit = max(max(pres / tol_feas, dres / tol_dual), max(relgap / tol_gap, compl / tol_compl))
        hist[it, 0] = pcost
        hist[it, 1] = pres
        hist[it, 2] = dres
        hist[it, 3] = relgap
        hist[it, 4] = compl
        hist[it, 5] = tau
        hist[it, 6] = kappa
        if merit < best_merit:
            yb[:] = y
            Zb[:] = Z
            taub, pres_b, dres_b, relgap_b = tau, pres, dres, relgap
            best_merit = merit
            since_best = 0
        else:
            since_best += 1
        if not has_warm and relgap <= warm_gap and pres <= warm_gap:
            for i in range(n):
                yw[i] = y[i] / tau
            for j in range(N):
                Zw[j] = Z[j] / tau
            has_warm = True
        if merit <= 1.0:
            status = _OPTIMAL
            break
        if hz < 0 and gz_inf / (-hz) <= tol_infeas:
            status = _PINF
            break
        if cy < 0 and pr_inf / (-cy) <= tol_infeas:
            status = _DINF
            break
        if since_best >= stall and best_merit < 1e3:
            status = _STALLED        # rounding limits progress: return the best iterate
            break
        if it == max_iter:
            break

        # ------------------------------------------------------ Schur complement, scaling
        code = _schur(blk, fptr, fa, fc, fv, Ri, RiT, ybuf, act, Bm, M, Lm, dm)
        if code != 0:
            status = code
            break
        _scaled(blk, Ri, lam, hi, hiso, rp, hh, rph, lam2, inv_lsum, inv_sqrt, Wk[0])
        _svec(blk, hh, hs)
        cmg[:] = np.dot(Bm, hs)                 # g = B h_scaled
        for i in range(n):
            tmpn[i] = cmg[i] + c[i]
            cmg[i] = c[i] - cmg[i]
        _cho_solve(Lm, dm, tmpn, v, n)
        den = np.dot(cmg, v) + np.dot(hh, hh) + kappa / tau

        # ------------------------------------------------------ predictor
        for i in range(n):
            r1[i] = -rd[i]
        for j in range(N):
            r2h[j] = -rph[j]
            rc[j] = -lam2[j]
        dtau, dkap = _lin_solve(Bm, blk, s1, s2, Lm, dm, hh, cmg, v, den, inv_lsum, tau, kappa, r1, r2h, -rg,
                                rc, -tau * kappa, D, Dr, tmpn, u, dy, Sh, Zh)
        a_aff = _step_length(blk, Sh, Zh, inv_sqrt, dtau, dkap, tau, kappa, 1.0, Wk, wv, cnt)
        # a_aff rounded down to a multiple of 1/8 (what the 3-step bisection of the numpy
        # version gave): the stronger centring took fewer iterations on warm closed loops
        a_aff = np.floor(a_aff * 8.0) / 8.0
        sigma = (1.0 - a_aff) ** 3

        # ------------------------------------------------------ corrector
        # residuals reduced by (1 - sigma), centring sigma mu, second-order term sym(Sh Zh)
        _second_order(blk, Sh, Zh, rc)
        for j in range(N):
            rc[j] += -lam2[j] + sigma * mu * eye[j]
        rt = -tau * kappa + sigma * mu - dtau * dkap
        f1 = -(1.0 - sigma)
        for i in range(n):
            r1[i] = f1 * rd[i]
        for j in range(N):
            r2[j] = f1 * rp[j]
            r2h[j] = f1 * rph[j]
        r3 = f1 * rg
        dtau, dkap = _lin_solve(Bm, blk, s1, s2, Lm, dm, hh, cmg, v, den, inv_lsum, tau, kappa, r1, r2h, r3,
                                rc, rt, D, Dr, tmpn, u, dy, Sh, Zh)
        alpha = min(1.0, step * _step_length(blk, Sh, Zh, inv_sqrt, dtau, dkap, tau, kappa,
                                             1.0 / step, Wk, wv, cnt))
        if alpha < 0.5 * a_aff:
            # the second-order term can block the step far from the central path (seen on
            # warm starts: alpha ~ 0.01 against a_aff ~ 0.6); then try the direction without it
            for j in range(N):
                rc[j] = -lam2[j] + sigma * mu * eye[j]
            dtau2, dkap2 = _lin_solve(Bm, blk, s1, s2, Lm, dm, hh, cmg, v, den, inv_lsum, tau, kappa, r1, r2h,
                                      r3, rc, -tau * kappa + sigma * mu, D, Dr, tmpn, u, dy2, Sh2, Zh2)
            a2 = min(1.0, step * _step_length(blk, Sh2, Zh2, inv_sqrt, dtau2, dkap2, tau, kappa,
                                              1.0 / step, Wk, wv, cnt))
            if a2 > alpha:
                alpha, dtau, dkap = a2, dtau2, dkap2
                dy[:] = dy2
                Sh[:] = Sh2
                Zh[:] = Zh2
        hist[it, 7] = a_aff
        hist[it, 8] = sigma
        hist[it, 9] = alpha

        # ------------------------------------------------------ scaling update, step
        alpha = _update_scaling(blk, alpha, lam, Sh, Zh, Ri, lam_new, Ri_new, Wk, wv, cnt)
        if alpha < 1e-10:
            status = _SMALLSTEP
            break
        # dS from the linearised primal equation itself (dS = G dy + h dtau + r2, exact in the
        # original coordinates) rather than as R Shat R^T: the primal residual then falls by
        # exactly 1 - alpha (1 - sigma) per step instead of drifting up near the optimum
        _spmv(Gs, dy, rp)
        for j in range(N):
            S[j] += alpha * (rp[j] + hi[j] * dtau + r2[j])
        for b in range(nb):
            k, o = blk[b, 0], blk[b, 1]
            kk = k * k
            # dZ = R^-T Zhat R^-1
            _congruence(RiT[o:o + kk].reshape((k, k)), Zh[o:o + kk].reshape((k, k)),
                        dZ[o:o + kk].reshape((k, k)), Wk[0], k)
        for j in range(N):
            Z[j] += alpha * dZ[j]
        for i in range(n):
            y[i] += alpha * dy[i]
        tau += alpha * dtau
        kappa += alpha * dkap
        lam[:] = lam_new
        Ri[:] = Ri_new
        hist[it, 10] = cnt[0]
        hist[it, 11] = cnt[1]
        hist[it, 12] = cnt[2]
        cnt[:] = 0
        it += 1
    return (status, it, y, Z, tau, kappa, hz, yb, Zb, taub, pres_b, dres_b, relgap_b, has_warm, yw, Zw)
