"""Where the runs of an experiment execute: a local process pool, or Ray tasks.

Both map one plain function over plain arguments and hand the results back as they
finish; every run is deterministic in its spec, so the two give the same results and the
tables, built from the results sorted by spec, the same bytes.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from isgmt_data.errors import InputError

__all__ = ["BACKENDS", "LocalBackend", "RayBackend", "make_backend"]


class LocalBackend:
    """A pool of ``workers`` processes on this machine (``spawn``: no forked torch state).

    Parameters
    ----------
    workers : int, optional
        Processes; default the machine's cores (``os.cpu_count()``). 1 runs in this
        process (no pool; simplest to debug).
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = max(1, int(workers or os.cpu_count() or 1))

    def map_unordered(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]) -> Iterator[Any]:
        """Yield ``fn(*a)`` for every ``a`` in ``args``, in the order they finish."""
        from isgmt_data._pool import can_spawn

        if self.workers == 1 or len(args) <= 1 or not can_spawn():
            for a in args:
                yield fn(*a)
            return
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(self.workers, len(args)), mp_context=ctx) as pool:
            pending = {pool.submit(fn, *a) for a in args}
            try:
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in done:
                        yield f.result()
            finally:
                for f in pending:
                    f.cancel()


class RayBackend:
    """Every call is a Ray task (one CPU each) on the cluster at ``address``.

    Parameters
    ----------
    address : str, optional
        A running cluster (``ray://host:10001`` or ``auto``); None starts a local Ray
        instance for this process, with ``workers`` CPUs.
    workers : int, optional
        CPUs of the local instance (ignored with an address).
    """

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise InputError("--backend ray needs Ray: pip install 'isgmt[ray]'") from None
        self._ray = ray
        self._started = False
        if not ray.is_initialized():
            kw: dict[str, Any] = {"address": address, "include_dashboard": False, "log_to_driver": False}
            if address is None:
                kw["num_cpus"] = max(1, int(workers or os.cpu_count() or 1))
            ray.init(**kw)
            self._started = True

    def map_unordered(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]) -> Iterator[Any]:
        """Yield ``fn(*a)`` for every ``a`` in ``args``, in the order the tasks finish."""
        remote = self._ray.remote(num_cpus=1)(fn)
        pending = [remote.remote(*a) for a in args]
        while pending:
            done, pending = self._ray.wait(pending, num_returns=1)
            yield self._ray.get(done[0])

    def shutdown(self) -> None:
        """Stop the Ray instance this backend started (not a cluster it joined)."""
        if self._started:
            self._ray.shutdown()
            self._started = False


BACKENDS = ("local", "ray")


def make_backend(name: str, *, workers: int | None = None, address: str | None = None) -> LocalBackend | RayBackend:
    """The backend called ``name`` (``local`` or ``ray``).

    Raises
    ------
    InputError
        Another name, ``--address`` without ``ray``, or Ray not installed.
    """
    name = str(name).lower()
    if name == "local":
        if address is not None:
            raise InputError("--address is for --backend ray")
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(address, workers)
    raise InputError(f"--backend {name}: choose one of {', '.join(BACKENDS)}")
