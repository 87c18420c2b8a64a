"""The worker pool: :class:`WorkerPool`, its process supervision and its job queue in one object."""

from __future__ import annotations

import functools
import itertools
import os
import pickle
import threading
from collections import deque
from typing import TYPE_CHECKING, Any, Callable

from app.inference import jobs
from app.inference.cpu_budget import thread_environment
from app.inference.worker_pool.interface import PoolStatus, WorkerSpec, WorkerStatus
from app.inference.worker_pool.job_queue import JobQueue
from app.inference.worker_pool.records import _Slot, _Ticket
from app.inference.worker_pool.supervision import Supervision

if TYPE_CHECKING:
    from app.settings import Settings


class WorkerPool(Supervision, JobQueue):
    """See the package docstring. Use :meth:`start`, then :meth:`run` (async) or :meth:`submit`."""

    @classmethod
    def for_settings(cls, settings: Settings, execute: Callable[[Any, Any], Any] | None = None) -> WorkerPool:
        """The service's pool: ``settings.workers`` workers of ``settings.worker_threads`` threads each,
        running ``execute`` (:func:`app.inference.jobs.execute` by default) on the settings' model store."""
        setup = functools.partial(jobs.setup, backend=settings.backend, onnx_cache=str(settings.onnx_cache))
        spec = WorkerSpec(str(settings.model_store.resolve()), settings.worker_threads, settings.warmup,
                          settings.log_level, setup=setup, execute=execute or jobs.execute)
        return cls(spec, settings.workers, settings.queue_size, settings.start_method)

    def __init__(self, spec: WorkerSpec, workers: int = 1, queue_size: int = 8,
                 start_method: str = "spawn") -> None:
        import multiprocessing

        if workers < 1:
            raise ValueError("a pool needs at least one worker")
        if queue_size < 0:
            raise ValueError("queue_size must be >= 0")
        self.spec = spec
        self.queue_size = queue_size
        self._ctx = multiprocessing.get_context(start_method)
        self._spec_blob = pickle.dumps(spec)  # unpickled by the worker once its thread limits are set
        self._worker_env = thread_environment(spec.threads)
        self._slots = [_Slot(i, state="starting") for i in range(workers)]
        self._pending: deque[_Ticket] = deque()
        self._lock = threading.Lock()
        self._ids = itertools.count(1)
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._draining = False
        self._stop_deadline = 0.0
        self._avg_run_s = 1.0
        self.counters: dict[str, int] = {k: 0 for k in (
            "submitted", "completed", "failed", "crashed", "retried", "poisoned", "rejected", "expired", "dropped",
            "restarts")}

    @property
    def ready(self) -> bool:
        with self._lock:
            return not self._draining and all(s.state in ("ready", "busy") for s in self._slots)

    def status(self) -> PoolStatus:
        with self._lock:
            workers = tuple(WorkerStatus(s.index, s.pid, s.state, s.ticket.request_id if s.ticket else None,
                                         s.restarts, s.error) for s in self._slots)
            return PoolStatus(workers, len(self._pending), self.queue_size,
                              sum(1 for s in self._slots if s.state == "busy"),
                              not self._draining and all(w.state in ("ready", "busy") for w in workers),
                              dict(self.counters))
