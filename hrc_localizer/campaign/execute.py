"""Running a campaign's tasks on Dask (`distributed`): a `LocalCluster` of worker processes on this machine
by default, or an existing cluster by its scheduler address. Results are appended to the store as each run
ends, in completion order; runs already in the store are not run again."""
from __future__ import annotations

import logging
import os
from contextlib import contextmanager
from typing import Callable, Sequence

from hrc_localizer.campaign.plan import RunTask
from hrc_localizer.campaign.results import ResultStore


def _client(workers: int | None, scheduler: str | None):
    """(client, cluster or None). Worker processes run one task at a time with one thread each (numerics
    and ONNX Runtime single-threaded: K workers use K cores)."""
    from distributed import Client, LocalCluster
    if scheduler:
        return Client(scheduler, timeout="30s"), None
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # inherited by the worker processes
    # no dashboard; the scheduler's HTTP server (health routes) still starts: on a free port, so that a
    # second campaign on the machine does not warn about port 8787
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                           dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                           silence_logs=logging.ERROR)
    return Client(cluster), cluster


@contextmanager
def dask_session(workers: int | None, scheduler: str | None = None):
    """A Dask client for the duration of a `with` block (`_client`), closed with its cluster after it."""
    client, cluster = _client(workers, scheduler)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_tasks(tasks: Sequence[RunTask], store: ResultStore, *, workers: int | None = None,
              scheduler: str | None = None, progress: Callable[[int, int, float], None] | None = None) -> dict:
    """Run the tasks not yet in `store` on Dask; returns {"ran", "skipped", "failed", "wall_s"}. A run that
    raises is stored as a row with its `error` (and run again on resume)."""
    from distributed import as_completed
    from hrc_localizer.campaign.worker import execute
    from hrc_localizer.runtime.timing import Stopwatch
    done = store.done_ids()
    todo = [t for t in tasks if t.run_id not in done]
    watch = Stopwatch()
    failed = 0
    if todo:
        with dask_session(workers, scheduler) as client:
            futures = client.map(execute, todo, key=[f"run-{t.run_id}" for t in todo], pure=False)
            task_of = {f.key: t for f, t in zip(futures, todo)}
            for k, fut in enumerate(as_completed(futures), 1):
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - one broken run must not lose the others
                    t = task_of[fut.key]
                    row = {"run_id": t.run_id, "scenario": t.scenario, "requested": t.method, "index": t.index,
                           "run_seed": t.run_seed, "error": f"{type(exc).__name__}: {exc}"}
                    failed += 1
                store.append(row)
                if progress is not None:
                    progress(k, len(todo), watch.wall_s)
    return {"ran": len(todo), "skipped": len(tasks) - len(todo), "failed": failed,
            "wall_s": watch.wall_s}
