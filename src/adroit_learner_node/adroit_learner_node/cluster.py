"""Independent jobs on a Ray cluster: an `Executor` whose tasks run wherever the cluster has cores.

Ray is the field's usual engine for spreading Python work over machines. `RayExecutor` gives
the same `submit` / `map` / `shutdown` as the local `ProcessPoolExecutor` of `parallel`, so every
caller of `parallel.process_pool` runs on a cluster unchanged: ``adroit evaluate`` (trials) and
``adroit generalize`` (demonstrations, local policies, network data, trainings, trials) take
``--cluster ADDRESS``, or Ray's own ``RAY_ADDRESS``. Each job is seeded by what it computes, not
by where it runs, so a cluster gives the local pool's results for the same seeds.

Every machine of the cluster needs this project installed at the same path (``make setup``) and
Ray's authentication token (``RAY_AUTH_TOKEN_PATH``); docs/generalization.md ("On a cluster") shows
how to start one.
"""

from __future__ import annotations

import os
import pickle
from collections.abc import Callable
from concurrent.futures import Executor, Future

ADDRESS_VAR = "RAY_ADDRESS"
"""Ray's own variable naming the cluster to join."""

_initialized: set[bytes] = set()
"""In a Ray worker process: the keys of the (initializer, arguments) that have run there."""


def cluster_address(requested: str | None) -> str | None:
    """The cluster to use: `requested` (``--cluster``), else ``RAY_ADDRESS``, else None (local)."""
    address = requested if requested is not None else os.environ.get(ADDRESS_VAR)
    if address is not None and not address.strip():
        raise ValueError("--cluster: expected a Ray address (host:port), got ''")
    return address.strip() if address else None


def _run(initializer: Callable | None, initargs: tuple, init_key: bytes, fn: Callable, args: tuple,
         kwargs: dict):
    """A job in a Ray worker: the pool's initializer once per worker process (`init_key` names
    it and its arguments), then the job."""
    if initializer is not None and init_key not in _initialized:
        initializer(*initargs)
        _initialized.add(init_key)
    return fn(*args, **kwargs)


class RayExecutor(Executor):
    """`concurrent.futures.Executor` over the Ray cluster at `address`.

    `initializer(*initargs)` runs once in each Ray worker process before its first job of this
    executor, as a `ProcessPoolExecutor`'s initializer runs once per process.
    """

    def __init__(self, address: str, initializer: Callable | None = None, initargs: tuple = ()):
        try:
            import ray
        except ImportError as exc:  # make setup installs it
            raise RuntimeError("--cluster: Ray is not installed; run `make setup`") from exc
        self._ray = ray
        if not ray.is_initialized():
            try:
                ray.init(address=address, log_to_driver=False, configure_logging=False)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise RuntimeError(f"--cluster {address}: cannot join the Ray cluster there: {exc}") from exc
            self._owns_connection = True
        else:
            self._owns_connection = False
        self._task = ray.remote(_run)
        self._initializer, self._initargs = initializer, initargs
        self._init_key = pickle.dumps((initializer, initargs))  # once here, not once per job
        self._closed = False

    def submit(self, fn: Callable, /, *args, **kwargs) -> Future:
        if self._closed:
            raise RuntimeError("cannot submit to a RayExecutor after shutdown")
        ref = self._task.remote(self._initializer, self._initargs, self._init_key, fn, args, kwargs)
        return ref.future()

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Disconnect from the cluster (its head and other workers keep running)."""
        if self._closed:
            return
        self._closed = True
        if self._owns_connection:
            self._ray.shutdown()
