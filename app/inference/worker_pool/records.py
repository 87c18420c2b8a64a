"""The pool's bookkeeping: a job's ticket (its state, deadline and future) and a worker's slot (its process,
pipe and state). Kept by :class:`~app.inference.worker_pool.pool.WorkerPool` under its lock."""

from __future__ import annotations

from concurrent.futures import Future, InvalidStateError
from dataclasses import dataclass, field
from typing import Any


@dataclass(eq=False)
class _Ticket:
    id: int
    job: Any
    request_id: str
    deadline: float
    submitted: float
    future: Future = field(default_factory=Future)
    state: str = "pending"       # pending | running | done | cancelled
    started: float | None = None
    payload: bytes | None = None  # the pickled message to a worker, kept so that a crashed job can run again
    crashes: list[str] = field(default_factory=list)  # "pid N died with signal SIGKILL", per worker it killed

    def resolve(self, value: Any = None, exc: BaseException | None = None) -> None:
        self.payload = None
        if self.state != "cancelled":
            self.state = "done"
        try:
            if exc is not None:
                self.future.set_exception(exc)
            else:
                self.future.set_result(value)
        except InvalidStateError:
            pass  # the caller already gave up


@dataclass(eq=False)
class _Slot:
    index: int
    process: Any = None
    conn: Any = None
    state: str = "dead"
    pid: int | None = None
    ticket: _Ticket | None = None
    restarts: int = 0
    failures: int = 0            # consecutive deaths before becoming ready
    restart_at: float | None = 0.0
    error: str | None = None
    eof: bool = False            # the pipe is closed: the worker is exiting, only its sentinel is left to wait on
