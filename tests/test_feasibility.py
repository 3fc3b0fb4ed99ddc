"""Certified bisection: max_sampling_interval and bisect_feasible."""
import numpy as np
import pytest

import sdmpc
from sdmpc.feasibility import certified_feasibility


@pytest.fixture(scope="module")
def unstable_single_vertex():
    return sdmpc.Problem(A=[[[0.0, 1.0], [2.0, 0.0]]], B=[[0.0], [1.0]], Q=np.eye(2), R=[[1.0]],
                         delta_max=0.1)


def test_max_sampling_interval_brackets_an_independently_checked_value(unstable_single_vertex):
    p = unstable_single_vertex
    res = sdmpc.max_sampling_interval(p, rtol=1e-3)
    assert res.value is not None and res.upper is not None
    assert res.upper - res.value <= 1e-3 * res.value
    assert 0.1 < res.value < 1.0
    # independent checks, each backend on its own: just below is certified feasible ...
    for name in ("cvxopt", "clarabel"):
        below = certified_feasibility(p.with_delta_max(res.value * (1 - 2e-3)), backends=[name])
        assert below.verdict == "feasible", (name, below.describe())
    # ... and just above it is not certified by either (infeasible or unknown)
    above = certified_feasibility(p.with_delta_max(res.upper * (1 + 2e-3)), backends=["cvxopt", "clarabel"])
    assert above.verdict != "feasible", above.describe()


def test_bisect_over_another_parameter(unstable_single_vertex):
    """The unstable pole a of x'' = a x + u at delta = 0.3: feasibility shrinks as a grows."""
    p = unstable_single_vertex

    def make(a):
        return sdmpc.Problem(A=[[[0.0, 1.0], [a, 0.0]]], B=p.B[0], Q=p.Q, R=p.R, delta_max=0.3)

    res = sdmpc.bisect_feasible(make, 0.1, 50.0, rtol=1e-2)
    assert res.value is not None and res.upper is not None and res.value < res.upper
    assert res.history[0].verdict == "feasible"


def test_bad_arguments(unstable_single_vertex):
    with pytest.raises(ValueError, match="need finite lo < hi"):
        sdmpc.bisect_feasible(lambda v: unstable_single_vertex, 1.0, 0.5)
    with pytest.raises(ValueError, match="x0 must be a vector of length 2"):
        certified_feasibility(unstable_single_vertex, x0=[1.0])
