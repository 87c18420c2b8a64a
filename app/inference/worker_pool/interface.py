"""What a worker pool is given and what it answers: the workers' spec, a job's outcome, the pool's
status and the error of a job that raised something unexpected. Shared by every job runner (the Ray host's
too), so they live apart from the pool's machinery."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from app.inference import jobs


class WorkerError(RuntimeError):
    """A job raised something that is not a domain error (a bug); the message names it."""


@dataclass(frozen=True)
class WorkerSpec:
    """What each worker does: ``setup(store, warmup)`` once, then ``execute(state, job)`` per job.

    ``setup`` and ``execute`` must be importable module-level functions (they are pickled by name), or a
    ``functools.partial`` of one (the service's binds the backend: :meth:`WorkerPool.for_settings`).
    """

    store: str
    threads: int = 1
    warmup: bool = True
    log_level: str = "INFO"
    setup: Callable[[str, bool], Any] = jobs.setup
    execute: Callable[[Any, Any], Any] = jobs.execute


@dataclass(frozen=True)
class PoolOutcome:
    result: Any
    queue_ms: float        # from submit until a worker took the job
    run_ms: float          # inside the worker
    worker_pid: int


@dataclass(frozen=True)
class WorkerStatus:
    index: int
    pid: int | None
    state: str             # starting | ready | busy | dead | stopped
    request_id: str | None
    restarts: int
    error: str | None


@dataclass(frozen=True)
class PoolStatus:
    workers: tuple[WorkerStatus, ...]
    queue_depth: int
    queue_size: int
    busy: int
    ready: bool
    counters: dict[str, int]
