"""Each backend's vectorisation convention, checked on a hand-computable SDP.

    min  y1 + 2 y2 - y3
    s.t. [[y1, 1], [1, y2]] >= 0                       -> y1 y2 >= 1
         [[1, y3, 0], [y3, 1, y3], [0, y3, 1]] >= 0    -> 1 - 2 y3^2 >= 0

Optimum: y1 = sqrt(2), y2 = 1/sqrt(2), y3 = 1/sqrt(2); value 2 sqrt(2) - 1/sqrt(2).
Dual: Z1 = [[1, -sqrt(2)], [-sqrt(2), 2]] (G^T Z = c forces its diagonal), and Z2 = [[a, b, c], ...]
with -2 (b + b') = ... checked through G^T Z = c and complementarity <Z, S> = 0.
The (0, 2) entry of the 3x3 block is a constant 0: a triangle convention mixed up between
upper and lower (or a missing sqrt(2)) moves y3 onto it and changes the answer.
"""
import numpy as np
import pytest
import scipy.sparse as sp

import sdmpc
from sdmpc.formulation.conic import Block, ConicForm
from tests.conftest import core_backends


def tiny_form():
    blocks = (Block("A", "test", 2, 0), Block("B", "test", 3, 4))
    G = np.zeros((13, 3))
    h = np.zeros(13)
    # block A, column-major 2x2: (0,0)=y1, (1,0)=1, (0,1)=1, (1,1)=y2
    G[0, 0] = 1.0
    G[3, 1] = 1.0
    h[1] = h[2] = 1.0
    # block B, column-major 3x3 at offset 4
    def pos(i, j):
        return 4 + i + 3 * j
    for i in range(3):
        h[pos(i, i)] = 1.0
    for i, j in ((0, 1), (1, 2)):
        G[pos(i, j), 2] = G[pos(j, i), 2] = 1.0
    return ConicForm(problem=None, c=np.array([1.0, 2.0, -1.0]), G=sp.csc_matrix(G), h0=h,
                     H=sp.csc_matrix((13, 0)), blocks=blocks, var_slices={}, theta_slices={},
                     margin=0.0, scale_delta=False, nesting=False)


def assert_hand_sdp_solution(form, raw, outcomes=("solved",)):
    """The optimum and the dual of :func:`tiny_form`, in sdmpc's stacked layout."""
    assert raw.outcome in outcomes, raw.solver_status
    r = 1 / np.sqrt(2)
    # the objective is exact to solver accuracy; y1, y2 only to ~sqrt(gap) (flat optimum)
    assert abs(form.c @ raw.y - (2 * np.sqrt(2) - r)) < 1e-7
    np.testing.assert_allclose(raw.y, [np.sqrt(2), r, r], rtol=1e-4)
    # dual in the stacked full-block layout: stationarity G^T Z = c and zero duality gap
    np.testing.assert_allclose(form.G.T @ raw.Z, form.c, atol=1e-6)
    assert abs(form.c @ raw.y + form.h0 @ raw.Z) < 1e-6
    Z1 = raw.Z[:4].reshape(2, 2, order="F")
    np.testing.assert_allclose(Z1, [[1, -np.sqrt(2)], [-np.sqrt(2), 2]], atol=1e-4)
    for Zb in (Z1, raw.Z[4:].reshape(3, 3, order="F")):
        np.testing.assert_allclose(Zb, Zb.T, atol=1e-9)
        assert np.linalg.eigvalsh(Zb)[0] > -1e-7


@pytest.mark.parametrize("name", core_backends())
def test_hand_checkable_sdp(name):
    form = tiny_form()
    assert_hand_sdp_solution(form, sdmpc.backends.get(name).setup(form).solve_conic(form.h0))


def test_registry_and_unavailable_errors():
    avail = sdmpc.backends.available()
    assert {"clarabel", "cvxopt"} <= set(avail)
    with pytest.raises(sdmpc.BackendUnavailable, match="unknown backend") as err:
        sdmpc.backends.get("no-such-solver")
    assert isinstance(err.value, ValueError)
    assert err.value.available == avail and "clarabel" in str(err.value)


def test_unknown_solver_option_is_an_error(cstr_form):
    with pytest.raises(ValueError, match="unknown Clarabel option 'tol_gapp'"):
        sdmpc.backends.get("clarabel").setup(cstr_form, tol_gapp=1e-8)
    with pytest.raises(ValueError, match="kktsolver must be one of"):
        sdmpc.backends.get("cvxopt").setup(cstr_form, kktsolver="magic")


@pytest.mark.parametrize("x, match", [
    ([0.1], "x must be a vector of length 2"),
    ([np.nan, 1.0], "x contains NaN or inf"),
    ([0.0, 0.0], "x must be non-zero"),
    ("abc", "x must be a real vector"),
])
def test_bad_state(cstr, x, match):
    with pytest.raises(ValueError, match=match):
        sdmpc.solve_lmi(cstr.problem, x)


def test_bad_problem_argument():
    with pytest.raises(ValueError, match="problem must be an sdmpc.Problem"):
        sdmpc.solve_lmi({"A": 1}, [1.0])
    with pytest.raises(ValueError, match="margin must be a finite number"):
        sdmpc.formulate(sdmpc.examples.cstr().problem, margin=-1.0)
