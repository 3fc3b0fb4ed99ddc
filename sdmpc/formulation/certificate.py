"""Backend-independent certificates, recomputed in numpy from what a solver returned.

All tolerances of the status rule live here, in one place.

Feasibility (the primal certificate). For every PSD block S_b (the paper's block F_b <= 0
negated, margin included) the violation is ``max(0, -lambda_min(S_b)) / max(1, ||S_b||_2)``
in the normalised coordinates the solver saw; ``max_violation`` is the worst one over all
blocks, plus the requirement M > 0 (Cholesky must succeed, else the violation is inf).

The design.md measure is relative to the block's largest eigenvalue, which on these badly
scaled blocks (eps Q^-1 entries ~1e3 beside M eigenvalues ~1e-4) lets a 10 % too small eps
pass at 7e-8. So a second, scale-invariant measure is required too: the smallest eigenvalue
of the Jacobi-scaled block ``D^-1/2 S D^-1/2`` (D = diag(S), a congruence, so PSD-ness is
unchanged), ``scaled_violation``. Certified solutions reach <= 2e-8; lowering eps by 0.1 %
gives 2e-5. Both must pass for "feasible".

Optimality (the dual certificate). For the dual ``max -<h, Z>  s.t.  G^T vec(Z) = c, Z >= 0``
the duality gap ``c^T y + <h, Z>`` is recomputed from the solver's dual blocks, relative to
``max(1, |c^T y|)``, together with the dual residual and the dual PSD violation.

Infeasibility (a Farkas certificate). A Z >= 0 with ``G^T vec(Z) = 0`` and ``<h, Z> < 0`` proves
that no y gives S(y) >= 0. In floating point: the solver's Z is projected onto the PSD cone and
normalised to <h, Z> = -1; then every feasible y must satisfy ``y^T r >= 1`` with
``r = G^T vec(Z)``, so no feasible point exists with ``||y||_2 < 1 / ||r||_2`` — a radius bound
(:func:`check_farkas`, ``verified`` when the radius exceeds :data:`FARKAS_RADIUS`), which is
all a residual r != 0 can give. A proof needs exact arithmetic:
:func:`sdmpc.formulation.exact.prove_infeasible`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "TOL_VIOLATION", "TOL_SCALED_VIOLATION", "TOL_GAP", "TOL_DUAL", "FARKAS_RADIUS",
    "Certificate", "certify", "check_farkas", "FarkasEvidence",
]

#: largest relative eigenvalue violation accepted as "feasible"
TOL_VIOLATION = 1e-7
#: largest violation of the Jacobi-scaled blocks accepted as "feasible"
TOL_SCALED_VIOLATION = 1e-6
#: largest relative duality gap accepted as "optimal"
TOL_GAP = 1e-6
#: largest relative dual residual / dual PSD violation accepted for the gap to count
TOL_DUAL = 1e-6
#: smallest radius (in the normalised unknowns) of the ball a Farkas certificate must exclude
FARKAS_RADIUS = 1e6


@dataclass
class Certificate:
    max_violation: float
    worst_block: str
    block_violations: dict
    strict_slack: float          # min over strict blocks of lambda_min(S) + margin (> 0: strict LMIs hold)
    gap: float | None            # relative duality gap (None without a dual)
    dual_residual: float | None
    dual_violation: float | None
    scaled_violation: float = np.inf   # worst violation of the Jacobi-scaled blocks

    @property
    def feasible(self) -> bool:
        return self.max_violation <= TOL_VIOLATION and self.scaled_violation <= TOL_SCALED_VIOLATION

    @property
    def gap_ok(self) -> bool:
        return (self.gap is not None and self.gap <= TOL_GAP and self.dual_residual <= TOL_DUAL
                and self.dual_violation <= TOL_DUAL)


@dataclass
class FarkasEvidence:
    """What a solver's infeasibility claim is worth, checked by sdmpc.

    ``verified``: the floating-point check passes, i.e. no feasible point with ``||y|| <
    radius`` (normalised unknowns) for a radius of at least :data:`FARKAS_RADIUS` — a bound,
    not a proof (the stabilisation problem is invariant under scaling up, so its feasible
    points may all lie further out). ``proof``: the exact rational verification of
    :func:`sdmpc.formulation.exact.prove_infeasible` (None if not attempted); only
    ``proved`` makes a solution "infeasible".
    """

    verified: bool
    radius: float                # no feasible y with ||y|| < radius
    psd_clip: float              # relative size of the negative part removed from Z
    h_dot_z: float               # <h, Z> before normalisation (must be < 0)
    message: str
    proof: object = None         # sdmpc.formulation.exact.ExactFarkas, or None

    @property
    def proved(self) -> bool:
        return self.proof is not None and bool(self.proof.proved)


def _group_eigs(mats):
    """Eigenvalues (ascending) of a stack of square matrices, symmetrised first."""
    return np.linalg.eigvalsh(0.5 * (mats + mats.transpose(0, 2, 1)))


def _block_eigs(form, stacked):
    """Eigenvalues of every block, as {block index: eigenvalue array}, vectorised per size."""
    out = {}
    for k, idx, pos in form.size_groups():
        lam = _group_eigs(stacked[pos].reshape(len(idx), k, k))
        for i, l in zip(idx, lam):
            out[int(i)] = l
    return out


def _jacobi_scaled(mats):
    """D^-1/2 S D^-1/2 with D = |diag S| floored (a congruence: PSD-ness is unchanged)."""
    d = np.abs(np.diagonal(mats, axis1=1, axis2=2))
    d = np.maximum(d, 1e-12 * d.max(axis=1, keepdims=True) + 1e-300)
    r = 1.0 / np.sqrt(d)
    return mats * r[:, :, None] * r[:, None, :]


def _relative_violation(lam):
    """Per block: max(0, -lambda_min) / max(1, max |lambda|), from ascending eigenvalues."""
    return np.maximum(0.0, -lam[:, 0]) / np.maximum(1.0, np.maximum(-lam[:, 0], lam[:, -1]))


def _all_violations(form, S, Z=None):
    """Everything the certificate needs from the eigenvalues, one batched eigvalsh per size.

    Per block size the primal blocks S_b, their Jacobi-scaled versions and (with a dual) the
    dual blocks Z_b are stacked into one array and passed to a single ``eigvalsh`` call: the
    on-line hot path then makes one LAPACK batch per size (3 for the CSTR) instead of one per
    measure, and no per-block Python work beyond naming the results.
    Returns (primal violation per block, lambda_min per block, worst scaled violation,
    dual violation per block or None), block arrays in the order of ``form.blocks``.
    """
    nb = len(form.blocks)
    viol = np.empty(nb)
    lam_min = np.empty(nb)
    dviol = np.empty(nb) if Z is not None else None
    scaled = 0.0
    for k, idx, pos in form.size_groups():
        c = len(idx)
        Sm = S[pos].reshape(c, k, k)
        Sm = 0.5 * (Sm + Sm.transpose(0, 2, 1))
        parts = [Sm, _jacobi_scaled(Sm)]
        if Z is not None:
            Zm = Z[pos].reshape(c, k, k)
            parts.append(0.5 * (Zm + Zm.transpose(0, 2, 1)))
        lam = np.linalg.eigvalsh(np.concatenate(parts))
        viol[idx] = _relative_violation(lam[:c])
        lam_min[idx] = lam[:c, 0]
        scaled = max(scaled, float(np.max(-lam[c:2 * c, 0])))
        if Z is not None:
            dviol[idx] = _relative_violation(lam[2 * c:])
    return viol, lam_min, max(0.0, scaled), dviol


def _violations(form, stacked):
    """{block name: relative violation} and the eigenvalues per block (not on the hot path)."""
    eigs = _block_eigs(form, stacked)
    viol = {}
    for i, b in enumerate(form.blocks):
        lam = eigs[i]
        viol[b.name] = max(0.0, -float(lam[0])) / max(1.0, float(np.max(np.abs(lam))))
    return viol, eigs


def _scaled_violation(form, stacked) -> float:
    """max over blocks of -lambda_min(D^-1/2 S D^-1/2), D = |diag S| (floored), batched by size."""
    worst = 0.0
    for k, idx, pos in form.size_groups():
        mats = stacked[pos].reshape(len(idx), k, k)
        mats = 0.5 * (mats + mats.transpose(0, 2, 1))
        lam = np.linalg.eigvalsh(_jacobi_scaled(mats))[:, 0]
        worst = max(worst, float(np.max(-lam)))
    return max(0.0, worst)


def certify(form, y: np.ndarray, h: np.ndarray, Z: np.ndarray | None = None) -> Certificate:
    """Primal certificate of ``y`` and, with a dual ``Z`` (stacked full blocks), the gap."""
    y = np.asarray(y, dtype=float)
    if not np.all(np.isfinite(y)):
        return Certificate(np.inf, "non-finite solution", {}, -np.inf, None, None, None, np.inf)
    S = form.slack(y, h)
    dual = Z is not None and bool(np.all(np.isfinite(Z)))
    viol_arr, lam_min, scaled, dv = _all_violations(form, S, Z if dual else None)
    blocks = form.blocks
    viol = dict(zip([b.name for b in blocks], viol_arr.tolist()))
    strict = [lam + form.margin for lam, b in zip(lam_min.tolist(), blocks)
              if b.kind in ("13c", "13d", "nest")]
    M = form.unpack(y)[0]
    try:
        np.linalg.cholesky(M)
        viol["M>0"] = 0.0
    except np.linalg.LinAlgError:
        viol["M>0"] = np.inf
    worst = max(viol, key=viol.get)
    gap = dres = dviol = None
    if dual:
        cy = float(form.c @ y)
        gap = abs(cy + float(h @ Z)) / max(1.0, abs(cy))
        dres = float(np.max(np.abs(form.dual_map(Z) - form.c))) / max(1.0, float(np.max(np.abs(form.c))))
        dviol = float(dv.max()) if dv.size else 0.0
    return Certificate(
        max_violation=float(viol[worst]), worst_block=worst, block_violations=viol,
        strict_slack=min(strict) if strict else np.inf, gap=gap, dual_residual=dres,
        dual_violation=dviol, scaled_violation=scaled,
    )


def check_farkas(form, h: np.ndarray, Z: np.ndarray | None) -> FarkasEvidence:
    """Verify a claimed infeasibility certificate Z (stacked full blocks) in numpy."""
    if Z is None or not np.all(np.isfinite(Z)):
        return FarkasEvidence(False, 0.0, np.nan, np.nan, "the solver returned no certificate")
    clip = 0.0
    eig = {}
    for k, idx, pos in form.size_groups():
        mats = Z[pos].reshape(len(idx), k, k)
        mats = 0.5 * (mats + mats.transpose(0, 2, 1))
        lam, vec = np.linalg.eigh(mats)
        for i, l, v in zip(idx, lam, vec):
            eig[int(i)] = (l, v)
    Zp = np.zeros_like(Z)
    total = 0.0
    for i, b in enumerate(form.blocks):
        l, v = eig[i]
        total += float(np.sum(np.abs(l)))
        clip += float(np.sum(np.abs(np.minimum(l, 0.0))))
        P = (v * np.maximum(l, 0.0)) @ v.T
        Zp[b.span] = P.ravel(order="F")
    hz = float(h @ Zp)
    rel_clip = clip / total if total > 0 else np.nan
    if not hz < 0:
        return FarkasEvidence(False, 0.0, rel_clip, hz, f"<h, Z> = {hz:.3g} is not negative")
    Zn = Zp / (-hz)
    r = form.dual_map(Zn)
    rn = float(np.linalg.norm(r))
    radius = np.inf if rn == 0 else 1.0 / rn
    ok = radius >= FARKAS_RADIUS
    msg = (f"Farkas certificate {'verified' if ok else 'too weak'}: no feasible point with "
           f"||y||_2 < {radius:.3g} (normalised unknowns; required >= {FARKAS_RADIUS:g}); "
           f"<h,Z> = {hz:.3g}, ||G^T Z|| = {rn:.3g} after normalisation")
    return FarkasEvidence(ok, radius, rel_clip, hz, msg)
