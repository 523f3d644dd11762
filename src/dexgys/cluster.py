"""Per-object and per-query work as Ray tasks, on a cluster or a local Ray instance (the optional `cluster` extra).

The builder (`dexgys.build.builder`) and the model evaluation (`dexgys.inference.evaluate`) hand pure functions to
a `RayPool`; the tasks read and write no files (their inputs travel with them, their outputs come back), so
workers need no shared file system, and the caller writes every file exactly as a local run does. A task runs on
one CPU with a fixed torch thread count: poses are bit-reproducible for one count only (summation order).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import torch

from dexgys.errors import DexgysError

# Environment variables a task needs to find what the driver finds (hand model files) and to stay on one thread.
FORWARDED_ENV = ("DEXGYS_ASSET_DIR", "DEXGYS_CACHE_DIR", "MUJOCO_GL", "PYOPENGL_PLATFORM")


class ClusterError(DexgysError, RuntimeError):
    """Ray is missing, or its cluster could not be reached."""


def ray_available() -> bool:
    """Whether the optional `ray` package can be imported."""
    try:
        import ray  # noqa: F401  (optional dependency: imported only to ask)
    except ImportError:
        return False
    return True


def _call(fn: Callable[..., Any], threads: int, *args: Any) -> Any:
    """A task's body: the driver's torch thread count, then the function (top-level object refs resolved)."""
    torch.set_num_threads(threads)
    return fn(*args)


class RayPool:
    """Runs functions as one-CPU Ray tasks; `address` None starts (or joins) a local instance, else joins it."""

    def __init__(self, address: str | None = None, num_cpus: int | None = None, threads: int = 1) -> None:
        try:
            import ray  # optional dependency (the `cluster` extra): imported only where a user asks for Ray
        except ImportError:
            raise ClusterError("--ray needs the optional `cluster` extra: pip install 'dexgys[cluster]'") from None
        self._ray = ray
        self.threads = threads
        env = {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}
        env["OMP_NUM_THREADS"] = str(threads)
        self._started = not ray.is_initialized()
        if self._started:
            kw: dict[str, Any] = {
                "runtime_env": {"env_vars": env},
                "include_dashboard": False,
                "log_to_driver": False,
                "configure_logging": False,
            }
            if address is None:
                kw["num_cpus"] = num_cpus
            try:
                ray.init(address=address, **kw)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise ClusterError(f"--ray {address or '(local)'}: {exc}") from None
        self._remote = ray.remote(num_cpus=1)(_call)

    def map_unordered(self, fn: Callable[..., Any], jobs: Iterable[tuple[Any, ...]]) -> Iterator[tuple[int, Any]]:
        """Yields (job index, result) of fn(*job) for every job, as the tasks finish; a task's error is raised."""
        ray = self._ray
        refs = {self._remote.remote(fn, self.threads, *job): i for i, job in enumerate(jobs)}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield refs[ref], ray.get(ref)

    def put(self, value: Any) -> Any:
        """A reference to `value` in Ray's object store (sent to every node once, not once per task)."""
        return self._ray.put(value)

    def close(self) -> None:
        """Shut the local instance down if this pool started it."""
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()

    def __enter__(self) -> RayPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
