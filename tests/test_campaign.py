"""Campaigns: determinism, Dask == serial row for row, resumability, errors recorded."""
import csv

import numpy as np
import pytest

from sdmpc.campaign import CampaignSpec, RunContext, run_campaign, summarise
from sdmpc.io import example_to_dict

NUMERIC = ("J", "gamma0", "ratio", "max_constraint", "steps", "fallbacks")


@pytest.fixture(scope="module")
def spec(pendulum):
    return CampaignSpec(example=example_to_dict(pendulum), controllers=("offline", "nominal"),
                        backends=("clarabel",), runs=4, seed=7, t_final=1.0)


@pytest.fixture(scope="module")
def context(spec):
    return RunContext(spec)


def _rows(store):
    return {(int(r["run"]), r["controller"], r["backend"]): r for r in store.rows}


def test_serial_campaign_is_deterministic_and_complete(spec, context, tmp_path):
    a = run_campaign(spec, tmp_path / "a", context=context)
    b = run_campaign(spec, tmp_path / "b", context=context)
    assert len(a.rows) == len(spec.tasks()) == 8
    ra, rb = _rows(a), _rows(b)
    assert ra.keys() == rb.keys()
    for k in ra:
        assert ra[k]["x0"] == rb[k]["x0"] and ra[k]["J"] == rb[k]["J"]
    # the same run index gives every controller the same x0, drawn inside the first ellipsoid
    tab = context.offline["clarabel"]
    for i in range(spec.runs):
        x0 = np.array(ra[(i, "offline", "clarabel")]["x0"].split(), dtype=float)
        assert ra[(i, "nominal", "-")]["x0"] == ra[(i, "offline", "clarabel")]["x0"]
        assert x0 @ tab.M_inv[0] @ x0 <= 1
    s = summarise(a.rows)
    assert s.total == 8 and s.errors == 0 and s.constraint_violations == 0


def test_resume_skips_finished_runs_and_drops_a_torn_line(spec, context, tmp_path):
    out = tmp_path / "r"
    small = CampaignSpec(**{**spec.__dict__, "runs": spec.runs})
    store = run_campaign(small, out, context=context)
    path = store.path
    lines = path.read_text().splitlines()
    # simulate an interruption: the last two rows lost, the one before torn mid-write
    path.write_text("\n".join(lines[:-3]) + "\n" + lines[-3][: len(lines[-3]) // 2])
    calls = []
    store2 = run_campaign(small, out, context=context, progress=lambda d, t: calls.append(d))
    keys = [(r["run"], r["controller"], r["backend"]) for r in store2.rows]
    assert len(keys) == len(set(keys)) == len(small.tasks())
    assert calls[0] == len(small.tasks()) - 3            # 3 runs redone, the rest skipped
    with path.open() as f:
        assert len(list(csv.DictReader(f))) == len(small.tasks())


def test_a_run_that_raises_is_recorded(pendulum, tmp_path):
    far = ((50.0, 50.0), (0.1, 0.0))        # the first is outside the table: the look-up raises
    spec = CampaignSpec(example=example_to_dict(pendulum), controllers=("offline",), backends=("clarabel",),
                        runs=2, t_final=0.3, initial_states="file", states=far)
    store = run_campaign(spec, tmp_path / "e")
    rows = _rows(store)
    assert "OutsideTableError" in rows[(0, "offline", "clarabel")]["error"]
    assert rows[(1, "offline", "clarabel")]["error"] == ""
    assert summarise(store.rows).errors == 1


def test_other_out_dir_campaign_is_refused(spec, context, tmp_path):
    run_campaign(spec, tmp_path / "x", context=context)
    other = CampaignSpec(**{**spec.__dict__, "seed": 8})
    with pytest.raises(ValueError, match="holds another campaign"):
        run_campaign(other, tmp_path / "x", context=context)


def test_bad_specs(pendulum):
    ex = example_to_dict(pendulum)
    with pytest.raises(ValueError, match="controllers must be a non-empty subset"):
        CampaignSpec(example=ex, controllers=("magic",))
    with pytest.raises(ValueError, match="runs must be a positive integer"):
        CampaignSpec(example=ex, runs=0)


def test_dask_local_cluster_equals_serial(spec, context, tmp_path):
    pytest.importorskip("distributed")
    serial = _rows(run_campaign(spec, tmp_path / "s", context=context))
    dask = _rows(run_campaign(spec, tmp_path / "d", workers=2))
    assert serial.keys() == dask.keys()
    for k, r in serial.items():
        assert r["x0"] == dask[k]["x0"]
        for f in NUMERIC:
            a, b = float(r[f] or "nan"), float(dask[k][f] or "nan")
            assert (np.isnan(a) and np.isnan(b)) or abs(a - b) <= 1e-9 * max(1.0, abs(a)), (k, f, a, b)


def test_missing_dask_is_reported_not_a_crash(spec, tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)     # import distributed -> ImportError
    with pytest.raises(ValueError, match=r"pip install 'sdmpc\[dask\]'"):
        run_campaign(spec, tmp_path / "nodask", workers=2)
