"""Regression of the optimal eps on the suite (``sdmpc.examples.suite()``): one pin per problem,
at its x0, each cross-checked by at least two independent backends.

Provenance (2026-12-15, ``python benchmarks/default_backend.py``, default formulation: margin
1e-9, delta_max congruence; sdmpc's certificate and status rule of main at 3b4f7db; cold solves;
ipm = sdmpc's own interior point, cvxopt 1.3 LDL, clarabel 0.11, sdpa tuned preset, cvxpy with
CLARABEL): beside each pin the eps of every backend that returned "optimal" there (or verified a
Farkas certificate) and their largest relative deviation from the pin (which is ipm's value).
In CI ipm re-solves every case and a fast second backend (``CROSS``) re-solves the cases where
it certified the pin in that run; the other cross-checks are the recorded provenance (cvxopt
takes 10-90 s per solve at n >= 5 on the shared machine). The tolerance 1e-5 is above the worst
recorded agreement (5.1e-6, clarabel on random-n5-m1-v2) and far below an eps 10 % too low.
"""
import os

import numpy as np
import pytest

import sdmpc
from sdmpc.backends import DEFAULT_BACKEND

REL_TOL = 1e-5

PINS = {
    "cstr": (2079.307622, "cvxopt 2079.307693, clarabel 2079.307701, sdpa 2079.307758, cvxpy 2079.307701; 6.5e-8"),
    "spring-mass-k2": (9.35738826, "cvxopt 9.357388074; 2.0e-8 (clarabel, sdpa, cvxpy: dual residual fails)"),
    "spring-mass-k3.09": (None, "no certified optimum: feasible points (certificate passes) ipm 1.19e6, cvxopt "
                                "3.13e6, sdpa 5.18e5 (gap 4.4), none with a verified gap"),
    "spring-mass-paper": ("infeasible", "Farkas verified: cvxopt, sdpa (ipm: no verdict)"),
    "inverted-pendulum": (11.90716259, "cvxopt 11.90716255, clarabel 11.90716255, cvxpy 11.90716255; 3.7e-9"),
    "aircraft-pitch": (0.8833241183, "cvxopt 0.8833241528; 3.9e-8 (clarabel failed, sdpa inaccurate)"),
    "cart-pendulum": (0.102218645, "cvxopt 0.102218634; 1.1e-7 (clarabel, sdpa, cvxpy inaccurate)"),
    "dc-servo": (0.6241528887, "cvxopt 0.6241528883, clarabel 0.6241528881, sdpa 0.6241528881; 9.7e-10"),
    "random-n2-m1-v1-unstable-s1": (0.2416817137, "cvxopt 0.2416817134, clarabel 0.2416813808, sdpa 0.2416817476; 1.4e-6"),
    "random-n2-m1-v3-stable-xb-s2": (0.04398880841, "cvxopt 0.04398880762, clarabel 0.04398880533, sdpa 0.04398882042; 2.7e-7"),
    "random-n3-m1-v2-unstable-xb-s3": (0.1306688728, "cvxopt 0.1306688722, clarabel 0.1306690218, sdpa 0.1306688724; 1.1e-6"),
    "random-n3-m2-v4-stable-s4": (0.05962027504, "cvxopt 0.05962027315, clarabel 0.05962031127, sdpa 0.05962027746; 6.1e-7"),
    "random-n4-m1-v6-unstable-s5": ("infeasible", "Farkas verified: ipm, cvxopt"),
    "random-n4-m2-v3-stable-s6": (0.08180688434, "cvxopt 0.08180688257, clarabel 0.08180690874, sdpa 0.08180690677; 3.0e-7"),
    "random-n4-m2-v2-unstable-xb-s7": (0.8445700357, "cvxopt 0.8445700311; 5.4e-9 (clarabel, sdpa, cvxpy inaccurate)"),
    "random-n5-m1-v2-stable-xb-s8": (0.06802577599, "cvxopt 0.06802577308, clarabel 0.06802612216, sdpa 0.06802578248; 5.1e-6"),
    "random-n5-m2-v4-unstable-s9": (0.09737360139, "cvxopt 0.09737360002, clarabel 0.09737358698, sdpa 0.09737360961; 1.5e-7"),
    "random-n5-m3-v1-unstable-xb-s10": (6.574437942, "cvxopt 6.574437747, clarabel 6.574441738; 5.8e-7"),
    "random-n6-m2-v2-unstable-xb-s11": (3.986176147, "cvxopt 3.986176138; 2.1e-9 (clarabel, sdpa, cvxpy inaccurate)"),
    "random-n6-m3-v3-stable-s12": (0.08989252393, "cvxopt 0.08989252276, clarabel 0.08989257997, sdpa 0.08989253491; 6.2e-7"),
    "random-n6-m1-v5-unstable-s13": ("infeasible", "Farkas verified: ipm, cvxopt, sdpa"),
    "random-n7-m2-v1-stable-xb-s14": (0.07681109874, "cvxopt 0.07681109702, clarabel 0.07681119287, sdpa 0.07681112178; 1.2e-6"),
    "random-n7-m3-v2-unstable-s15": (0.2089222565, "cvxopt 0.2089222564, clarabel 0.2089217708; 2.3e-6"),
    "random-n8-m2-v2-unstable-xb-s16": (0.2053750086, "cvxopt 0.2053749945, clarabel 0.2053752745; 1.3e-6"),
}

#: the second backend re-solved in CI (fast there, and certified in the provenance run)
CROSS = {
    "cstr": "sdpa", "spring-mass-k2": "cvxopt", "spring-mass-paper": "sdpa", "inverted-pendulum": "clarabel",
    "aircraft-pitch": "cvxopt", "dc-servo": "sdpa", "random-n2-m1-v1-unstable-s1": "sdpa",
    "random-n2-m1-v3-stable-xb-s2": "sdpa", "random-n3-m1-v2-unstable-xb-s3": "sdpa",
    "random-n3-m2-v4-stable-s4": "sdpa", "random-n4-m2-v3-stable-s6": "sdpa",
    "random-n4-m2-v2-unstable-xb-s7": "cvxopt", "random-n5-m1-v2-stable-xb-s8": "sdpa",
    "random-n5-m3-v1-unstable-xb-s10": "clarabel",
    "random-n7-m2-v1-stable-xb-s14": "sdpa",
}


#: the backend solving a case first in CI where it is not ipm (ipm gives no verdict there)
PRIMARY = {"spring-mass-paper": "cvxopt"}


@pytest.fixture(scope="module")
def cases():
    return {c.name: c for c in sdmpc.examples.suite()}


@pytest.fixture(scope="module")
def forms(cases):
    return {}


def _form(forms, cases, name):
    if name not in forms:
        forms[name] = sdmpc.formulate(cases[name].problem)
    return forms[name]


def _check(sol, pin, who):
    if pin == "infeasible":
        # proved exactly (main's rule since the exact proofs), or at least the verified ray
        assert sol.status in ("infeasible", "no_point_within_radius"), (who, sol.status, sol.notes)
        assert sol.farkas is not None and sol.farkas.verified, (who, sol.notes)
    elif pin is None:
        assert sol.certificate is not None and sol.certificate.feasible, (who, sol.notes)
    else:
        # "optimal" in the provenance run; since the dual repair landed ipm's repaired gap is
        # 1.4e-6..7e-5 at most x0 ("inaccurate"): the pin checks the certified point's eps
        assert sol.status in ("optimal", "inaccurate") and sol.certificate.feasible, (who, sol.summary())
        assert abs(sol.eps - pin) <= REL_TOL * abs(pin), (who, sol.eps, pin)


def test_every_suite_problem_is_pinned(cases):
    assert set(PINS) == set(cases)
    assert set(CROSS) <= set(PINS)


#: infeasible cases whose exact rational proof (sdmpc.formulation.exact, run for every
#: "infeasible" claim) takes minutes on the shared machine: solved in CI only with SDMPC_SLOW=1
EXACT_PROOF_SLOW = {"random-n6-m1-v5-unstable-s13"}


@pytest.mark.parametrize("name", list(PINS))
def test_pinned_eps_at_x0(name, cases, forms):
    if name in EXACT_PROOF_SLOW and not os.environ.get("SDMPC_SLOW"):
        pytest.skip("exact infeasibility proof takes minutes here (set SDMPC_SLOW=1); provenance: ipm, cvxopt, sdpa")
    pin, _ = PINS[name]
    form = _form(forms, cases, name)
    x0 = cases[name].states["x0"]
    who = [PRIMARY.get(name, "ipm")] + ([CROSS[name]] if name in CROSS else [])
    for backend in who:
        if backend not in sdmpc.backends.available():
            pytest.skip(f"{backend} not installed here")
        _check(sdmpc.backends.get(backend).setup(form).solve(x0), pin, backend)


#: small problems whose every suite state the default re-solves in CI (the benchmark run checked
#: all 132 states: benchmarks/README.md)
SMALL = [n for n in PINS if n.startswith(("random-n2", "random-n3", "inverted", "dc-servo", "cstr"))]


@pytest.mark.skipif(sdmpc.backends.reason(DEFAULT_BACKEND) is not None, reason="default backend unavailable")
@pytest.mark.parametrize("name", SMALL)
def test_default_certifies_the_states_some_backend_certifies(name, cases, forms):
    """Every state of these problems that some backend certified in the provenance run (all
    but the edge states listed) is certified by the default path. The provenance run's
    "infeasible" was a verified Farkas ray (the rule before the exact proofs landed): today that
    is "infeasible" when proved exactly, else "no_point_within_radius" with the ray verified —
    as at random-n2-m1-v1's edge states, which are feasible with unknowns beyond radius 1e6."""
    uncertified = {"cstr": {"edge-in", "edge-out"}, "dc-servo": {"edge-in", "edge-out"}}
    solver = sdmpc.backends.get(DEFAULT_BACKEND).setup(_form(forms, cases, name))
    for label, x in cases[name].states.items():
        if label in uncertified.get(name, ()):
            continue
        sol = solver.solve(x)
        if sol.status == "no_point_within_radius" or (sol.status == "inaccurate" and label.startswith("edge")):
            # a radius-bounded ray, or a certified feasible point with unknowns beyond that radius
            # (random-n2-m1-v1 edge-out: ipm eps = 2.2e10, certificate passes)
            ray = sol.farkas is not None and sol.farkas.verified
            feasible = sol.certificate is not None and sol.certificate.feasible
            assert label.startswith("edge") and (ray or feasible), (name, label, sol.notes)
            continue
        assert sol.status in ("optimal", "infeasible"), (name, label, sol.summary(), sol.notes)
        if label == "tiny" and sol.status == "optimal":
            assert sol.relaxed and np.isfinite(sol.eps)
