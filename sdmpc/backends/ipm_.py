"""sdmpc's own primal-dual interior-point method for small dense block-diagonal SDPs.

The problem is the ConicForm as it stands, ``min c^T y  s.t.  S = h + G y >= 0`` (every block
PSD), with the dual ``max -<h, Z>  s.t.  G^T vec(Z) = c, Z >= 0``. On the CSTR it has 16
unknowns and 11 blocks of sizes 3, 10 and 12: general-purpose solvers spend most of their
time on interfaces and sparse KKT machinery, while the Schur complement here is a 16 x 16
matrix. This module solves it with

* the **homogeneous self-dual embedding** (as CVXOPT's ``conelp``; variables y, S, Z, tau,
  kappa): any interior start works, and an infeasible problem ends with ``kappa/tau`` large and
  a Farkas certificate ``Z`` (``G^T Z ~ 0``, ``<h, Z> < 0``) that
  :func:`sdmpc.formulation.check_farkas` verifies;
* the **Nesterov-Todd scaling** per block, computed as in CVXOPT from the Cholesky factors
  ``S = Ls Ls^T``, ``Z = Lz Lz^T`` and the SVD ``Lz^T Ls = U diag(lam) V^T``: ``R = Ls V lam^-1/2``
  satisfies ``R^-1 S R^-T = R^T Z R = diag(lam)``, and ``R^-1 = lam^-1/2 U^T Lz^T`` needs no
  inverse. The scaling is updated multiplicatively in the scaled space (the small eigenvalues
  of S and Z stay accurate), S and Z additively (the residuals fall by the factor the Newton
  step aims for), as CVXOPT does;
* the **Schur complement** ``M_ij = <P_i, P_j>`` with ``P_i = R^-1 F_i R^-T`` (F_i the block
  columns of G), built per group of equal block sizes from a dense array of the F_i
  precomputed once (``_prepare``): two batched matmuls per group and one (n x N)(N x n)
  product per iteration (N = sum of k^2), factored once per iteration by Cholesky;
* **Mehrotra's predictor-corrector** (sigma = (1 - alpha_affine)^3, second-order correction in
  the scaled space; when the correction blocks the step, the plain centred direction is tried);
  step lengths by bisection on batched Cholesky tests (LAPACK's eigenvalue solvers cost
  ~30 us per 12 x 12 matrix on the development machine, its Cholesky ~1.5 us);
* the primal step taken from the linearised equation ``dS = G dy + h dtau + r`` itself (the
  primal residual then falls exactly as the Newton step intends), and at the end a
  least-norm **dual polish** onto ``G^T Z = c`` (the dual residual is the last to converge);
* a **warm start** from the previous step's (y, Z) (``warm_start=True``): the previous optimum
  is on the boundary of the cone, so S = h + G y and Z are moved to the interior (eigenvalues
  floored at ``warm_floor`` / ``warm_floor_dual`` relative to each block's largest) and the
  embedding restarts there with tau = 1, kappa = <S, Z>/nu. On a CSTR closed loop this saves
  ~30 % of the iterations (median 12.5 against 18 cold; benchmarks/README.md); the relaxed
  form's first solve starts from the full form's last solution. A re-centring that raises
  every eigen-pair's product to a common mu0 was tried and took more iterations.

Near the optimum the Schur complement's condition number passes 1/eps_machine and progress
stops at relative accuracies of about 1e-9 on the CSTR; the method then returns its best
iterate (solver status "stalled", outcome "inaccurate"), and sdmpc's certificate decides as for
every backend: the status is never taken from this module's word.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..solution import RawResult
from .base import Backend

#: Defaults. Residuals are measured like the certificate measures them (max-norm, relative
#: to max(1, ||h||_inf) and max(1, ||c||_inf)), with room below its 1e-7 / 1e-6 tolerances.
DEFAULTS = {
    "max_iter": 60,          # iteration cap (cold CSTR solves need ~30)
    "tol_feas": 1e-11,       # primal residual ||S - h - G y||_inf, relative (tight: OfflineMPC's
                             # x^T M^-1 x <= 1 + 1e-6 check amplifies it by ||M^-1 x||^2 ~ 1e4)
    "tol_dual": 1e-5,        # dual residual ||G^T Z - c||_inf, relative, before the dual polish
    "tol_gap": 1e-8,         # relative duality gap |c^T y + <h, Z>|
    "tol_compl": 1e-7,       # relative complementarity <S, Z>
    "tol_infeas": 1e-8,      # ||G^T Z||_inf / -<h, Z> for a Farkas certificate (check_farkas
                             # needs ||.||_2 <= 1e-6; 1e-9 was out of reach on some start points)
    "step": 0.99,            # fraction of the step to the boundary of the cone
    "dual_start": 100.0,     # cold start Z0 = dual_start * I; the CSTR's optimal dual is ~1e5
                             # (x0: 0.1 -> 32 iterations, 1 -> 29, 10 -> 24, 100 -> 21, 1e3 -> 23,
                             # 3e3: the far infeasible state no longer detected); pendulum and
                             # spring-mass iteration counts were insensitive to it
    "warm_floor": 1e-8,      # warm start: eigenvalue floor of S relative to each block's largest
    "warm_floor_dual": 1e-6, # ... and of Z (measured on CSTR closed loops: 1e-8 / 1e-6 best)
    "stall": 3,              # iterations without progress before returning the best iterate
    "verbose": False,
}


@dataclass
class _Group:
    """The blocks of one size k: F (count, n, k, k) and their stack positions (count, k*k)."""

    k: int
    count: int
    F: np.ndarray
    pos: np.ndarray
    Fk: np.ndarray = None     # the same F_i as (count, k, n k): [a, i k + b] = F_i[a, b]

    def __post_init__(self):
        if self.Fk is None:
            c, n, k, _ = self.F.shape
            self.Fk = np.ascontiguousarray(self.F.transpose(0, 2, 1, 3).reshape(c, k, n * k))

    @property
    def size(self) -> int:
        return self.count * self.k * self.k


@dataclass
class _Data:
    groups: list
    G: np.ndarray            # dense G, rows in group order (N, n)
    perm: np.ndarray         # stack index of every internal (group-order) entry
    c: np.ndarray
    nu: int                  # barrier parameter of the cone: sum of block sizes
    opts: dict
    G_pinv: np.ndarray       # (n, N) pseudo-inverse of G, for the cold primal start


def _sym(X):
    return 0.5 * (X + np.swapaxes(X, -1, -2))


class IpmBackend(Backend):
    """Primal-dual interior point (self-dual embedding, NT direction, Mehrotra); numpy only."""

    name = "ipm"
    modules = ()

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
        for key in ("tol_feas", "tol_dual", "tol_gap", "tol_compl", "tol_infeas", "dual_start", "warm_floor", "warm_floor_dual"):
            try:
                opts[key] = float(opts[key])
            except (TypeError, ValueError):
                opts[key] = float("nan")
            if not opts[key] > 0:
                raise ValueError(f"{key} must be a number > 0, got {options.get(key)!r}")
        if not 0 < float(opts["step"]) < 1:
            raise ValueError(f"step must be a number in (0, 1), got {opts['step']!r}")
        G = np.asarray(form.G.toarray(), dtype=float)
        n = G.shape[1]
        groups, perm = [], []
        for k, idx, pos in form.size_groups():
            # pos[b] lists the entries of block b column by column; reshaped in C order each
            # k x k slice is the block's transpose, i.e. the block itself (symmetric, checked)
            F = G[pos].reshape(len(idx), k, k, n)
            if not np.allclose(F, F.transpose(0, 2, 1, 3), rtol=0, atol=1e-12 * max(1.0, np.abs(F).max())):
                raise ValueError("form.G has non-symmetric block columns: not a symmetric SDP")
            groups.append(_Group(k, len(idx), np.ascontiguousarray(F.transpose(0, 3, 1, 2)), pos))
            perm.append(pos.ravel())
        perm = np.concatenate(perm)
        Gd = np.ascontiguousarray(G[perm])
        if np.linalg.matrix_rank(Gd) < n:
            raise ValueError("form.G does not have full column rank: the Schur complement is singular")
        return _Data(groups=groups, G=Gd, perm=perm, c=np.asarray(form.c, dtype=float).copy(),
                     nu=int(sum(g.k * g.count for g in groups)), opts=opts, G_pinv=np.linalg.pinv(Gd))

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
        return super()._run(data, form, h)

    def _solve(self, data, h, warm):
        t0 = time.perf_counter()
        raw = _solve_hsd(data, np.asarray(h, dtype=float), warm)
        raw.solve_time = time.perf_counter() - t0
        return raw


# ---------------------------------------------------------------------- helpers
def _split(data, v):
    """Internal (group-order) vector -> list of (count, k, k) views."""
    out, o = [], 0
    for g in data.groups:
        out.append(v[o:o + g.size].reshape(g.count, g.k, g.k))
        o += g.size
    return out


def _join(mats):
    return np.concatenate([np.ravel(m) for m in mats])


def _eye_blocks(data):
    return [np.broadcast_to(np.eye(g.k), (g.count, g.k, g.k)).copy() for g in data.groups]


def _floor_eigenvalues(mats, rel):
    """Each block with its eigenvalues raised to >= rel * max(1, its largest |eigenvalue|)."""
    out = []
    for X in mats:
        lam, V = np.linalg.eigh(_sym(X))
        top = np.maximum(1.0, np.abs(lam).max(axis=1, keepdims=True))
        out.append((V * np.maximum(lam, rel * top)[:, None, :]) @ np.swapaxes(V, -1, -2))
    return out


def _shift_inside(mats):
    """CVXOPT's initial-point rule: if the blocks are not comfortably PD, add (1 - lambda_min) I."""
    lmin = min(float(np.linalg.eigvalsh(_sym(X))[:, 0].min()) for X in mats)
    scale = max(1.0, max(float(np.abs(X).max()) for X in mats))
    if lmin <= 1e-8 * scale:
        mats = [X + (1.0 - lmin) * np.eye(X.shape[-1]) for X in mats]
    return mats


def _start(data, hi, warm):
    """Initial (y, S, Z, tau, kappa, warm used) in the internal order.

    Cold: the least-squares primal point y0 = argmin ||h + G y|| shifted into the cone (as
    CVXOPT's conelp) and Z0 = dual_start * I. The embedding reduces all residuals at one rate,
    so the dual one (||G^T Z0|| ~ 3e3 on the CSTR) converges last; the dual polish at the end
    takes care of it, and the value of dual_start only trades iterations (see DEFAULTS).
    Warm: the previous (y, Z), eigenvalues floored (moved off the boundary of the cone).
    """
    n = data.c.size
    if warm is not None:
        y0, Z0 = warm
        if y0 is not None and np.shape(y0) == (n,) and np.all(np.isfinite(y0)):
            y = np.array(y0, dtype=float)
            S = _floor_eigenvalues(_split(data, hi + data.G @ y), data.opts["warm_floor"])
            if Z0 is not None and np.shape(Z0) == (data.perm.size,) and np.all(np.isfinite(Z0)):
                Z = _floor_eigenvalues(_split(data, np.asarray(Z0, dtype=float)[data.perm]),
                                       data.opts["warm_floor_dual"])
            else:
                Z = [data.opts["dual_start"] * e for e in _eye_blocks(data)]
            sz = float(_join(S) @ _join(Z))
            return y, S, Z, 1.0, max(sz / data.nu, 1e-12), True
    y = -(data.G_pinv @ hi)
    S = _shift_inside(_split(data, hi + data.G @ y))
    return y, S, [data.opts["dual_start"] * e for e in _eye_blocks(data)], 1.0, 1.0, False


def _nt_factors(Ls, Lz):
    """NT scaling from Cholesky factors S = Ls Ls^T, Z = Lz Lz^T (batched).

    With Lz^T Ls = U diag(lam) V^T: R = Ls V lam^-1/2 and R^-1 = lam^-1/2 U^T Lz^T, so that
    R^-1 S R^-T = R^T Z R = diag(lam) (CVXOPT's construction; no matrix inverse).
    """
    U, lam, Vt = np.linalg.svd(np.swapaxes(Lz, -1, -2) @ Ls)
    rl = 1.0 / np.sqrt(lam)
    R = (Ls @ np.swapaxes(Vt, -1, -2)) * rl[:, None, :]
    Ri = rl[:, :, None] * (np.swapaxes(U, -1, -2) @ np.swapaxes(Lz, -1, -2))
    return lam, R, Ri


class _Stop(Exception):
    pass


# ---------------------------------------------------------------------- the algorithm
def _solve_hsd(data, h, warm):
    o = data.opts
    c, Gd, groups = data.c, data.G, data.groups
    hi = h[data.perm]                       # internal order
    hb = _split(data, hi)
    hscale = max(1.0, float(np.abs(hi).max()))
    cscale = max(1.0, float(np.abs(c).max()))
    y, S, Z, tau, kappa, warm_used = _start(data, hi, warm)
    info = {"warm": warm_used}
    try:
        scal = [_nt_factors(np.linalg.cholesky(_sym(Sb)), np.linalg.cholesky(_sym(Zb))) for Sb, Zb in zip(S, Z)]
    except np.linalg.LinAlgError as exc:
        return RawResult(None, None, "failed", f"initial point not interior: {exc}", 0, info=info)
    Si, Zi = _join(S), _join(Z)
    eyes = [np.eye(g.k) for g in groups]
    eye = _join([np.broadcast_to(e, (g.count, g.k, g.k)) for e, g in zip(eyes, groups)])
    offsets = np.cumsum([0] + [g.size for g in groups])
    sl = [slice(offsets[j], offsets[j + 1]) for j in range(len(groups))]
    status, outcome = "max iterations", "inaccurate"
    best, best_merit, since_best = None, np.inf, 0
    it = 0
    for it in range(o["max_iter"] + 1):
        # ---------------------------------------------------------- residuals, stopping
        rp = Si - Gd @ y - hi * tau
        GtZ = Gd.T @ Zi
        rd = GtZ - c * tau
        cy, hz = float(c @ y), float(hi @ Zi)
        rg = kappa + cy + hz
        sz = float(Si @ Zi)
        mu = (sz + tau * kappa) / (data.nu + 1)
        pcost = cy / tau
        pres = float(np.abs(rp).max()) / tau / hscale
        dres = float(np.abs(rd).max()) / tau / cscale
        relgap = abs(cy + hz) / tau / max(1.0, abs(pcost))
        compl = sz / (tau * tau) / max(1.0, abs(pcost))
        merit = max(pres / o["tol_feas"], dres / o["tol_dual"], relgap / o["tol_gap"], compl / o["tol_compl"])
        if o["verbose"]:
            print(f"{it:3d} pcost={pcost:.9g} pres={pres:.2e} dres={dres:.2e} relgap={relgap:.2e} "
                  f"compl={compl:.2e} tau={tau:.2e} kappa={kappa:.2e}")
        if merit < best_merit:
            best, best_merit, since_best = (y.copy(), Zi.copy(), tau, pres, dres, relgap), merit, 0
        else:
            since_best += 1
        if merit <= 1.0:
            status, outcome = "optimal", "solved"
            break
        if hz < 0 and float(np.abs(GtZ).max()) / (-hz) <= o["tol_infeas"]:
            status, outcome = "primal infeasible", "infeasible"
            break
        if cy < 0 and float(np.abs(Si - Gd @ y).max()) / (-cy) <= o["tol_infeas"]:
            status, outcome = "dual infeasible", "failed"
            break
        if since_best >= o["stall"] and best_merit < 1e3:
            status = "stalled"   # rounding limits progress: return the best iterate
            break
        if it == o["max_iter"]:
            break
        try:
            y, Si, Zi, tau, kappa, scal = _iterate(data, hb, hi, y, Si, Zi, tau, kappa, scal, rp, rd, rg, mu,
                                                   eyes, eye, sl)
        except _Stop as exc:
            status = str(exc)
            break
    info.update(iterations=it, pres=best[3], dres=best[4], relgap=best[5], final_tau=tau, final_kappa=kappa)
    Zs = np.empty_like(Zi)
    if outcome == "infeasible":
        Zs[data.perm] = Zi
        return RawResult(y=None, Z=Zs / (-hz), outcome=outcome, solver_status=status, iterations=it, info=info)
    if outcome == "failed":
        return RawResult(y=None, Z=None, outcome=outcome, solver_status=status, iterations=it, info=info)
    yb, Zb, taub = best[:3]
    Zb = Zb / taub
    # dual polish: the least-norm correction onto G^T Z = c. The method leaves a dual residual
    # ~1e3 times its primal one (the embedding reduces both at one rate from a start where the
    # dual one is larger); the correction is of that size, far below Z's scale (~1e5 on the
    # CSTR), so Z stays PSD to rounding, the gap moves by <h, dZ> only, and the certificate
    # (which recomputes everything) judges the result
    Zb = Zb - data.G_pinv.T @ (Gd.T @ Zb - c)
    Zs[data.perm] = Zb
    return RawResult(y=yb / taub, Z=Zs, outcome=outcome, solver_status=status, iterations=it, info=info)


def _iterate(data, hb, hi, y, Si, Zi, tau, kappa, scal, rp, rd, rg, mu, eyes, eye, sl):
    """One predictor-corrector step of the embedding; returns the new iterate and scaling."""
    o, c, Gd, groups = data.opts, data.c, data.G, data.groups
    n = c.size
    T = np.swapaxes
    lam_l = [s[0] for s in scal]
    Ri_l = [s[2] for s in scal]
    RiT_l = [T(Ri, -1, -2) for Ri in Ri_l]
    # ---------------------------------------------------------- Schur complement
    # P_i = R^-1 F_i R^-T per block (two batched matmuls per size group); B = [vec P_i]
    # as two batched (k x k)(k x n k) products per group on a precomputed layout of the F_i
    # (measured 30 % faster than broadcasting (count, 1, k, k) @ (count, n, k, k))
    Bp = []
    for g, Ri, RiT in zip(groups, Ri_l, RiT_l):
        X = (Ri @ g.Fk).reshape(g.count, g.k, n, g.k).transpose(0, 2, 1, 3).reshape(g.count, n * g.k, g.k)
        Bp.append((X @ RiT).reshape(g.count, n, g.k * g.k).transpose(1, 0, 2).reshape(n, -1))
    B = np.concatenate(Bp, axis=1)                                                     # (n, N)
    M = B @ B.T
    # Jacobi scaling before Cholesky keeps the pivots in range
    dm = np.sqrt(np.diag(M))
    if not (np.all(np.isfinite(M)) and np.all(dm > 0)):
        raise _Stop("singular Schur complement")
    try:
        Lm = np.linalg.cholesky(M / dm[:, None] / dm[None, :])
    except np.linalg.LinAlgError:
        raise _Stop("Schur complement not positive definite (rounding)") from None

    def msolve(b):                     # M^-1 b by the (scaled) Cholesky factor; an explicit
        # inverse of M is cheaper but wrecks the dual residual near the optimum (seen: 1e3)
        return sla.cho_solve((Lm, True), b / dm, check_finite=False) / dm

    def scale(v):                      # X -> R^-1 X R^-T per block
        return _join([Ri @ v[s].reshape(Ri.shape) @ RiT for Ri, RiT, s in zip(Ri_l, RiT_l, sl)])

    hh = _join([Ri @ X @ RiT for Ri, RiT, X in zip(Ri_l, RiT_l, hb)])
    g_ = B @ hh
    cmg = c - g_
    v = msolve(g_ + c)
    den = float(cmg @ v) + float(hh @ hh) + kappa / tau
    lamv = _join([lam[:, :, None] * e for lam, e in zip(lam_l, eyes)])
    lam2 = lamv * lamv
    inv_lsum = _join([2.0 / (lam[:, :, None] + lam[:, None, :]) for lam in lam_l])
    inv_sqrt = _join([1.0 / np.sqrt(lam[:, :, None] * lam[:, None, :]) for lam in lam_l])

    def lin_solve(r1, r2h, r3, rc, rt):
        """The linearised embedding, solved for (dy, Shat, Zhat, dtau, dkappa):

        G^T dZ - c dtau = r1,  dS - G dy - h dtau = r2,  dkappa + c^T dy + <h, dZ> = r3,
        lam o (Shat + Zhat) = rc,  kappa dtau + tau dkappa = rt   (o: symmetrised product),
        with r2h = R^-1 r2 R^-T, dS = R Shat R^T, dZ = R^-T Zhat R^-1. Eliminating Shat, Zhat
        and dkappa leaves M dy + (g + c) dtau = b1, (c - g)^T dy - (h_W + kappa/tau) dtau = b2.
        """
        D = rc * inv_lsum                      # Shat + Zhat
        Dr = D - r2h
        u = msolve(B @ Dr - r1)
        b2 = r3 - rt / tau - float(hh @ Dr)
        dtau = (float(cmg @ u) - b2) / den
        dy = u - v * dtau
        Sh = B.T @ dy + hh * dtau + r2h
        return dy, Sh, D - Sh, dtau, (rt - kappa * dtau) / tau

    def step_length(Sh, Zh, dtau, dkap, cap, bisections=6):
        """Largest alpha <= cap (to 2^-bisections relative, from below) keeping lam + alpha Shat and
        lam + alpha Zhat PD and tau, kappa >= 0.

        Found by bisection on batched Cholesky tests of I + alpha lam^-1/2 (.) lam^-1/2: on these
        small blocks LAPACK's Cholesky costs ~1/20 of an eigenvalue solve, and ~8 tests beat
        the exact eigvalsh (measured: ~40 % of the iteration time before).
        """
        a = cap
        if dtau < 0:
            a = min(a, -tau / dtau)
        if dkap < 0:
            a = min(a, -kappa / dkap)
        # all blocks zero-padded into one batch: one Cholesky call per test (per-call overhead
        # of numpy's linalg dominates on these sizes)
        X = np.zeros((2 * nblk, kmax, kmax))
        for s, g, o0 in zip(sl, groups, blk0):
            X[o0:o0 + g.count, :g.k, :g.k] = (Sh[s] * inv_sqrt[s]).reshape(g.count, g.k, g.k)
            X[nblk + o0:nblk + o0 + g.count, :g.k, :g.k] = (Zh[s] * inv_sqrt[s]).reshape(g.count, g.k, g.k)

        def interior(t):
            try:
                np.linalg.cholesky(eye_max + t * X)
                return True
            except np.linalg.LinAlgError:
                return False

        if interior(a):
            return a
        hi, lo = a, 0.5 * a
        while not interior(lo):
            hi, lo = lo, 0.5 * lo
            if lo < 1e-12:
                return 0.0
        for _ in range(bisections):
            mid = 0.5 * (lo + hi)
            if interior(mid):
                lo = mid
            else:
                hi = mid
        return lo

    kmax = max(g.k for g in groups)
    nblk = sum(g.count for g in groups)
    blk0 = np.cumsum([0] + [g.count for g in groups])[:-1]
    eye_max = np.eye(kmax)
    rph = scale(rp)
    # predictor (affine scaling): residuals and complementarity to zero
    dy, Sh, Zh, dtau, dkap = lin_solve(-rd, -rph, -rg, -lam2, -tau * kappa)
    a_aff = step_length(Sh, Zh, dtau, dkap, 1.0, bisections=3)   # only sets sigma
    sigma = (1.0 - a_aff) ** 3
    # corrector: residuals reduced by (1 - sigma), centring sigma*mu, second-order term
    sz_ = _join([_sym(Sh[s].reshape(g.count, g.k, g.k) @ Zh[s].reshape(g.count, g.k, g.k))
                 for s, g in zip(sl, groups)])
    rc = -lam2 + sigma * mu * eye - sz_
    rt = -tau * kappa + sigma * mu - dtau * dkap
    r1, r2, r3 = -(1 - sigma) * rd, -(1 - sigma) * rp, -(1 - sigma) * rg
    r2h = -(1 - sigma) * rph
    dy, Sh, Zh, dtau, dkap = lin_solve(r1, r2h, r3, rc, rt)
    alpha = min(1.0, o["step"] * step_length(Sh, Zh, dtau, dkap, 1.0 / o["step"]))
    if alpha < 0.5 * a_aff:
        # the second-order term can block the step far from the central path (seen on warm
        # starts: alpha ~ 0.01 against a_aff ~ 0.6); then try the direction without it
        d2 = lin_solve(r1, r2h, r3, -lam2 + sigma * mu * eye, -tau * kappa + sigma * mu)
        a2 = min(1.0, o["step"] * step_length(*d2[1:], 1.0 / o["step"]))
        if a2 > alpha:
            (dy, Sh, Zh, dtau, dkap), alpha = d2, a2
    # scaling update in the scaled space: lam + alpha Shat = L1 L1^T, lam + alpha Zhat = L2 L2^T,
    # then S = (R L1)(R L1)^T and Z = (R^-T L2)(R^-T L2)^T give the new factors directly
    for _ in range(20):
        try:
            new = []
            for (lam, R, Ri), e, s, g in zip(scal, eyes, sl, groups):
                # (Cholesky reads one triangle only: no symmetrisation needed)
                L1 = np.linalg.cholesky(lam[:, :, None] * e + alpha * Sh[s].reshape(g.count, g.k, g.k))
                L2 = np.linalg.cholesky(lam[:, :, None] * e + alpha * Zh[s].reshape(g.count, g.k, g.k))
                lam2_, R2, Ri2 = _nt_factors(L1, L2)
                new.append((lam2_, R @ R2, Ri2 @ Ri))
            break
        except np.linalg.LinAlgError:
            alpha *= 0.5                       # rounding put the step on the boundary
    else:
        raise _Stop("step too small")
    if alpha < 1e-10:
        raise _Stop("step too small")
    # dS from the linearised primal equation itself (dS = G dy + h dtau + r2, exact in the
    # original coordinates) rather than as R Shat R^T: the primal residual then falls by exactly
    # 1 - alpha (1 - sigma) per step instead of drifting up near the optimum (seen: 5e-9 -> 3e-7)
    dS = Gd @ dy + hi * dtau + r2
    dZ = _join([RiT @ Zh[s].reshape(Ri.shape) @ Ri for Ri, RiT, s in zip(Ri_l, RiT_l, sl)])
    if o["verbose"]:
        print(f"     a_aff={a_aff:.3f} sigma={sigma:.2e} alpha={alpha:.3f}")
    return (y + alpha * dy, Si + alpha * dS, Zi + alpha * dZ, tau + alpha * dtau, kappa + alpha * dkap, new)
