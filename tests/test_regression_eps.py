"""Regression tests of the optimal eps (one of the three things sdmpc's users asked for).

The pinned values and their provenance: :data:`tests.helpers.PINNED`.

The tolerance of the assertions, 1e-4 relative, is the issue's; the backends agree far better.
"""
import pytest

import sdmpc
from tests.helpers import PINNED, core_backends

REL_TOL = 1e-4


@pytest.fixture(scope="module")
def solvers(cstr_form):
    return {b: sdmpc.backends.get(b).setup(cstr_form) for b in core_backends()}


@pytest.mark.parametrize("x", list(PINNED))
def test_cstr_optimal_eps_pinned_and_agreeing(solvers, x):
    eps = {}
    for name, solver in solvers.items():
        sol = solver.solve(x)
        assert sol.status == "optimal", (name, sol.summary(), sol.notes)
        assert sol.max_violation <= 1e-7
        assert sol.gap is not None and sol.gap <= 1e-6
        eps[name] = sol.eps
    assert len(eps) >= 2
    for name, e in eps.items():
        assert abs(e - PINNED[x]) <= REL_TOL * PINNED[x], (name, e)


def test_default_solve_lmi_at_x0(cstr):
    """The default path (sdmpc.backends.DEFAULT_BACKEND: ipm, then sdpa where installed, then
    cvxopt) answers optimally on the CSTR, with the pinned eps."""
    assert sdmpc.backends.default_members()[0] == "ipm" and sdmpc.backends.default_members()[-1] == "cvxopt"
    sol = sdmpc.solve_lmi(cstr.problem, cstr.x0)
    # since the dual repair ipm's repaired gap at x0 is ~2e-6 (> 1e-6): cvxopt then answers
    assert sol.backend in sdmpc.backends.default_members() and sol.status == "optimal"
    assert sol.max_violation <= 1e-7
    assert sol.gamma == sol.eps
    assert abs(sol.eps - PINNED[(0.1, 2.0)]) <= REL_TOL * PINNED[(0.1, 2.0)]
    assert sol.setup_time > 0 and sol.solve_time > 0 and sol.iterations > 0


def test_margin_zero_limit_matches_independent_value(cstr):
    """margin -> 0 gives the infimum 2079.305 that SDPA found independently (docs/numerics.md#strictness-margin)."""
    sol = sdmpc.solve_lmi(cstr.problem, cstr.x0, backend="cvxopt", margin=0.0)
    assert sol.status == "optimal"
    assert abs(sol.eps - 2079.3052) <= 1e-5 * 2079.3052


def test_delta_congruence_leaves_eps_unchanged(cstr):
    """scale_delta is an exact equivalence: same eps at margin 0 (to solver accuracy)."""
    on = sdmpc.solve_lmi(cstr.problem, cstr.x0, backend="cvxopt", margin=0.0, scale_delta=True)
    off = sdmpc.solve_lmi(cstr.problem, cstr.x0, backend="cvxopt", margin=0.0, scale_delta=False)
    assert on.status == off.status == "optimal"
    assert abs(on.eps - off.eps) <= 1e-6 * on.eps


def test_repeated_solves_on_one_solver_stay_optimal(solvers):
    """Solver data is reused across states; solving x0, another state, then x0 again must give
    the same certified eps (Clarabel 0.11.1's in-place update failed exactly this)."""
    for name, solver in solvers.items():
        out = [solver.solve(x) for x in ((0.1, 2.0), (0.05, 1.0), (0.1, 2.0))]
        assert [s.status for s in out] == ["optimal"] * 3, name
        assert abs(out[2].eps - out[0].eps) <= 1e-8 * out[0].eps
