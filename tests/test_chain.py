"""Backend chains ("clarabel+cvxopt"): the next member answers when one gives no certificate."""
import pytest

import sdmpc

#: a CSTR state inside the first off-line ellipsoid where Clarabel 0.11.1 ends in
#: NumericalError while CVXOPT certifies eps = 1164.3154 (found by a campaign, 2026-12-14)
HARD = [0.085645122229497522, -10.278267484458475]


def test_chain_falls_through_to_a_certified_member(cstr_form):
    chain = sdmpc.backends.get("clarabel+cvxopt").setup(cstr_form)
    first = sdmpc.backends.get("clarabel").setup(cstr_form).solve(HARD)
    sol = chain.solve(HARD)
    assert first.status != "optimal"             # if Clarabel improves, pick another state
    assert sol.status == "optimal" and sol.backend == "cvxopt"
    assert abs(sol.eps - 1164.3154) <= 1e-4 * 1164.3154
    assert any("chain clarabel+cvxopt" in n for n in sol.notes)
    easy = chain.solve([0.1, 2.0])
    assert easy.backend == "clarabel" and easy.status == "optimal"


def test_chain_errors(cstr_form):
    with pytest.raises(sdmpc.BackendUnavailable, match="nope: unknown backend"):
        sdmpc.backends.get("clarabel+nope")
    with pytest.raises(ValueError, match="'tol_fees' is accepted by no member of the chain"):
        sdmpc.backends.get("clarabel+cvxopt").setup(cstr_form, tol_fees=1e-9)
    chain = sdmpc.backends.get("clarabel+cvxopt").setup(cstr_form, tol_feas=1e-9, maxiters=50)
    assert chain.solvers[0].options == {"tol_feas": 1e-9} and chain.solvers[1].options == {"maxiters": 50}
