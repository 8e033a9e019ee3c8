"""Where a study's runs run: Dask's distributed scheduler, on local worker processes or on a
running cluster (``jaxmpc study --workers N`` / ``--scheduler ADDRESS``). Each run is a task;
a task whose worker dies is run again on another (``tests/test_study_cluster.py``). Each run
is said as it completes ([`RunProgress`][jaxmpc.study_cluster.RunProgress]), here as in one process."""

from __future__ import annotations

import os
import time

from jaxmpc.diagnostics import window_label

__all__ = ["RunProgress", "check_workers", "check_scheduler", "max_workers", "study_client"]


#: Local worker processes per core at most: each is a whole JAX process running a whole
#: pipeline, so more than a few per core only thrash (and each holds its own memory).
WORKERS_PER_CORE = 4

#: Seconds a study waits to reach a scheduler before it reports it unreachable.
CONNECT_TIMEOUT_S = 5


def max_workers() -> int:
    """The cap on local workers: `WORKERS_PER_CORE` per core this process may use."""
    return WORKERS_PER_CORE * len(os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity")
                                  else range(os.cpu_count() or 1))


def check_workers(workers, required: bool = False) -> None:
    """``ValueError`` unless ``workers`` is an integer in ``[1, max_workers()]`` (or
    ``None``, when not ``required``)."""
    if workers is None and not required:
        return
    if workers is None or isinstance(workers, bool) or not isinstance(workers, int) \
            or workers < 1:
        raise ValueError(f"workers must be an integer >= 1; got {workers!r}")
    if workers > max_workers():
        raise ValueError(f"workers = {workers:,} is more than the cap of {max_workers()} "
                         f"({WORKERS_PER_CORE} per core of this machine)")


def check_scheduler(scheduler) -> None:
    """``ValueError`` unless ``scheduler`` is ``None`` or an address ``host:port`` or
    ``tcp://host:port``."""
    if scheduler is None:
        return
    if not isinstance(scheduler, str) or ":" not in scheduler.strip() \
            or not scheduler.strip().rpartition(":")[2].isdigit():
        raise ValueError(f"scheduler must be a Dask scheduler address such as "
                         f"'tcp://host:8786'; got {scheduler!r}")


def _keep_malloc_defaults() -> None:
    """Dask's nannies start each worker with ``MALLOC_TRIM_THRESHOLD_=65536``, which turns
    off glibc's adaptive mmap threshold: every large buffer XLA allocates is then mapped and
    unmapped afresh, and a closed loop runs some 2x slower (benchmarks/study_workers.json).
    The nannies of a local cluster live in this process and read the setting whenever they
    (re)start a worker, so it is dropped here for the rest of the process."""
    import dask

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    dask.config.set({"distributed.nanny.pre-spawn-environ": environ})


def study_client(workers: int | None = None, scheduler: str | None = None):
    """A ``distributed.Client`` for a study: on a running cluster (``scheduler``: its
    address, ``tcp://host:8786``) or on ``workers`` local worker processes (one thread
    each; each run is a whole pipeline). Needs ``pip install "jaxmpc[cluster]"``."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:
        raise ValueError("workers / scheduler need Dask's distributed scheduler: "
                         "pip install 'jaxmpc[cluster]'") from err
    if scheduler is not None:
        check_scheduler(scheduler)
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as err:
            raise ValueError(f"scheduler {scheduler!r} cannot be reached within "
                             f"{CONNECT_TIMEOUT_S} s ({err})") from err
    check_workers(workers, required=True)
    _keep_malloc_defaults()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    return Client(cluster)


class RunProgress:
    """Says each run of a study as it completes: its variant, data seed and headline
    figure, the runs done, the time elapsed and an estimate of the time left."""

    def __init__(self, total: int, metric: str, enabled: bool):
        self.total, self.metric, self.enabled = total, metric, enabled
        self.count, self.start = 0, time.perf_counter()

    def done(self, variant: str, seed: int, metrics: dict) -> None:
        self.count += 1
        if not self.enabled:
            return
        averages = metrics["average_value" if self.metric == "value" else "average"]
        key, value = list(averages.items())[-1]
        elapsed = time.perf_counter() - self.start
        left = elapsed / self.count * (self.total - self.count)
        print(f"study: {variant}, data seed {seed} done: {self.metric} over "
              f"{window_label(key)} {value:.4g} ({self.count}/{self.total} runs, "
              f"{elapsed:.0f} s elapsed, about {left:.0f} s left)", flush=True)
