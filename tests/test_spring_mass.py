"""The spring-mass truth (issue 3), with certified evidence from more than one backend.

Every "infeasible" below rests on a Farkas certificate verified in numpy by
:func:`sdmpc.formulation.certificate.check_farkas` (no feasible point within the radius
FARKAS_RADIUS = 1e6 of the normalised unknowns), never on a solver's status string; every
"feasible" on a point whose numpy certificate passes. Numbers quoted in README.md, "Examples".
"""
import numpy as np
import pytest

import sdmpc
from sdmpc.formulation.certificate import FARKAS_RADIUS, certify, check_farkas
from sdmpc.formulation.feasibility import stabilisation_form
from sdmpc.problem import Problem


@pytest.fixture(scope="module")
def stated():
    """The example as the paper states it: k in [0.5, 10], delta_max = 0.2, |u| <= 2, x0."""
    return sdmpc.examples.spring_mass()


def test_theorem1_as_stated_is_infeasible_at_x0(stated):
    form = sdmpc.formulate(stated.problem)
    # cvxopt and SDPA are independent interior-point codes; both return a certificate that
    # verifies (radii seen: cvxopt 2.1e8, SDPA 2.5e6). Clarabel ends in NumericalError.
    for name in ("cvxopt", "sdpa"):
        sol = sdmpc.backends.get(name).setup(form).solve(stated.x0)
        assert sol.status == "infeasible", (name, sol.message)
        assert sol.farkas.verified and sol.farkas.radius >= FARKAS_RADIUS
        assert sol.farkas.psd_clip < 1e-9          # the certificate is PSD as returned


@pytest.mark.parametrize("cost_rows, backends", [
    (True, ("clarabel", "cvxopt", "sdpa")),
    # the eps-free principal sub-blocks: infeasible for every eps. cvxopt refuses this form
    # (eps appears nowhere, so G is rank deficient), clarabel and SDPA certify it.
    (False, ("clarabel", "sdpa")),
])
def test_13c_13d_alone_are_infeasible_at_delta_0_2(stated, cost_rows, backends):
    """No state, no input bound, M >= I: no sampled-data gain is certified at all."""
    form = stabilisation_form(stated.problem, cost_rows=cost_rows)
    assert [b.kind for b in form.blocks].count("norm") == 1
    for name in backends:
        raw = sdmpc.backends.get(name).setup(form).solve_conic(form.h0)
        ev = check_farkas(form, form.h0, raw.Z)
        assert raw.outcome == "infeasible" and ev.verified, (name, raw.solver_status, ev.message)
        if not cost_rows:
            # the certificate does not involve eps at all: G's eps column is zero
            assert np.all(form.G[:, form.var_slices["eps"]].toarray() == 0)


def test_13c_13d_are_feasible_at_delta_0_1():
    """design.md thought (13c), (13d) infeasible at delta_max = 0.1 too; they are not.

    cvxopt's iterate after 30 iterations (capped; it never says "optimal" on this
    zero-objective problem) is a strictly feasible point: every block of -(13c), -(13d) has
    lambda_min >= 9.5e-4 > 0 and M >= 2.04 I, with eps = 3.2e7 (measured 2026-12-14; the cost
    bound is huge, but a certified gain exists).
    """
    p = sdmpc.examples.spring_mass(delta_max=0.1).problem
    form = stabilisation_form(p)
    raw = sdmpc.backends.get("cvxopt").setup(form, maxiters=30).solve_conic(form.h0)
    assert raw.y is not None
    cert = certify(form, raw.y, form.h0)
    assert cert.max_violation == 0.0 and cert.scaled_violation == 0.0
    lam = [np.linalg.eigvalsh(S)[0] for S in form.block_matrices(form.slack(raw.y, form.h0))]
    assert min(lam) > 1e-5          # strictly inside, far above rounding (~1e-8 here)


def test_theorem1_without_input_bound_is_feasible_at_delta_0_1(stated):
    """Second backend's evidence for feasibility at delta_max = 0.1: with the input bound
    dropped, Theorem 1 at x0 has a point whose numpy certificate passes from SDPA (double
    precision: eps = 8.9e5, "inaccurate" for its gap). The (M, L, N, eps) of any such point,
    divided by lambda_min(M), satisfies (13c), (13d) and M >= I. The optimum is eps = 243 248
    (SDPA-GMP certified optimal, gap 1e-15; cvxopt reaches the same eps, status "unknown";
    measured 2026-12-14): no feasible point can lie below it."""
    p0 = sdmpc.examples.spring_mass(delta_max=0.1).problem
    p = Problem(A=p0.A, B=p0.B, Q=p0.Q, R=p0.R, delta_max=0.1)
    sol = sdmpc.backends.get("sdpa").setup(sdmpc.formulate(p)).solve(stated.x0)
    assert sol.certificate is not None and sol.certificate.feasible, sol.message
    assert sol.eps >= 243248 * (1 - 1e-5), sol.eps


@pytest.mark.parametrize("delta", [0.1, 0.05])
def test_input_bound_from_x0_stays_infeasible_for_smaller_delta(stated, delta):
    """|u| <= 2 from x0 is what breaks the example: infeasible at delta_max = 0.1 and 0.05
    (also at 0.01: cvxopt's certificate verifies there, SDPA's is too weak)."""
    form = sdmpc.formulate(sdmpc.examples.spring_mass(delta_max=delta).problem)
    sol = sdmpc.backends.get("cvxopt").setup(form).solve(stated.x0)
    assert sol.status == "infeasible" and sol.farkas.verified, sol.message


def test_smaller_stiffness_range_is_feasible(stated):
    """k in [0.5, 2] at delta_max = 0.2 with |u| <= 2: certified optimal, eps = 9.35739
    (cvxopt and SDPA-GMP agree to 1e-6; value measured 2026-12-14)."""
    form = sdmpc.formulate(sdmpc.examples.spring_mass(k_max=2.0).problem)
    sol = sdmpc.backends.get("cvxopt").setup(form).solve(stated.x0)
    assert sol.status == "optimal", sol.message
    assert abs(sol.eps - 9.35739) <= 1e-5 * 9.35739
    assert np.max(np.abs(sol.K @ stated.x0)) <= 2.0 + 1e-6


def test_stabilisation_form_rejects_bad_arguments():
    with pytest.raises(ValueError, match="problem must be an sdmpc.Problem"):
        stabilisation_form("spring")
    with pytest.raises(ValueError, match="margin must be a finite number"):
        stabilisation_form(sdmpc.examples.spring_mass().problem, margin=np.nan)
