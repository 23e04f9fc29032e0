"""Worker processes for parallel trials and studies, on this machine or on a Ray cluster.

Workers are started with "spawn", not "fork": the parent often runs DDS,
executor or BLAS threads, and a child forked while one of them holds a lock
deadlocks (seen here: a study's forked workers hung after earlier ROS tests in
the same process). With a cluster address the same jobs go to Ray (`cluster`).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor


def worker_count(jobs: int, requested: int | None = None) -> int:
    """Processes to use for `jobs` independent jobs: one per core unless `requested`."""
    cores = requested or os.cpu_count() or 1
    return max(1, min(jobs, cores))


def process_pool(workers: int, initializer: Callable | None = None, initargs: tuple = (),
                 cluster: str | None = None) -> Executor:
    """A ProcessPoolExecutor of `workers` spawned processes, or, given a Ray `cluster` address,
    a `cluster.RayExecutor` there (whose cores set the parallelism; `workers` is unused)."""
    if cluster is not None:
        from adroit_learner_node.cluster import RayExecutor

        return RayExecutor(cluster, initializer, initargs)
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=initializer, initargs=initargs)
