"""Running a campaign: in process, on a local Dask cluster, or on an existing scheduler.

The driver submits every run not yet in the store, writes each row as its run completes
(``as_completed``), and skips keys already written — so a worker that dies mid-run (Dask
reschedules its task) or an interrupted and resumed campaign still ends with every run
exactly once. Workers keep one :class:`RunContext` per campaign (built on their first task)
on the Dask worker object, not in module globals.
"""
from __future__ import annotations

import os

from .spec import CampaignSpec
from .store import ResultStore
from .worker import RunContext

__all__ = ["run_campaign", "DASK_MISSING"]

DASK_MISSING = ("more than one worker needs Dask: pip install 'sdmpc[dask]' "
                "(or run with --workers 1)")


def _pin_threads():
    # one BLAS thread per worker process: results identical to a serial run, no oversubscription
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"


def _dask_task(spec: CampaignSpec, task):
    from distributed import get_worker

    worker = get_worker()
    cache = worker.__dict__.setdefault("_sdmpc_contexts", {})
    fp = spec.fingerprint()
    if fp not in cache:
        try:
            from threadpoolctl import threadpool_limits
            threadpool_limits(1)
        except ImportError:
            pass
        cache[fp] = RunContext(spec)
    return cache[fp].run(task)


def run_campaign(spec: CampaignSpec, out_dir, *, workers: int = 1, scheduler: str | None = None,
                 progress=None, context: RunContext | None = None) -> ResultStore:
    """Run every task of ``spec`` not yet in ``out_dir``; returns the store with all rows.

    ``progress(done, total)`` is called after each finished run (the CLI draws a bar with it).
    """
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    store = ResultStore(out_dir, spec)
    done = store.done()
    todo = [t for t in spec.tasks() if t.key not in done]
    total = len(spec.tasks())
    if progress:
        progress(len(done), total)
    if not todo:
        return store
    if workers == 1 and scheduler is None:
        ctx = context or RunContext(spec)
        for task in todo:
            store.append(ctx.run(task))
            if progress:
                progress(len(store.rows), total)
        return store
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ValueError(DASK_MISSING) from None
    cluster = None
    if scheduler is None:
        _pin_threads()
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None,
                               env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        # pure=False: a task is never deduplicated away; retries: a killed worker's task reruns
        futures = [client.submit(_dask_task, spec, t, pure=False, retries=2, key=f"sdmpc-{spec.fingerprint()}-{t.index}-{t.controller}-{t.backend}")
                   for t in todo]
        seen = set(done)
        for fut in as_completed(futures):
            try:
                row = fut.result()
            except Exception as exc:  # the task itself died (e.g. its worker was killed 3 times)
                t = todo[futures.index(fut)]
                row = {"run": t.index, "controller": t.controller, "backend": t.backend, "seed": spec.seed,
                       "error": f"task lost: {type(exc).__name__}: {exc}"}
            key = (int(row["run"]), row["controller"], row["backend"])
            if key in seen:
                continue
            seen.add(key)
            store.append(row)
            if progress:
                progress(len(store.rows), total)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return store
