"""The job queue: a bounded FIFO of tickets, each handed to an idle worker, answered from the worker's
message, dropped at its deadline, and sent once more after a crash (failed as a poison input the second
time). :class:`JobQueue` is one side of :class:`~app.inference.worker_pool.pool.WorkerPool`: the state it
uses is the pool's, made in ``WorkerPool.__init__`` and guarded by its lock."""

from __future__ import annotations

import asyncio
import logging
import math
import threading
import time
from collections import deque
from multiprocessing.reduction import ForkingPickler
from typing import Any

from app import errors
from app.errors import JobTimeout, Overloaded, PoisonInput
from app.inference.worker_pool.interface import PoolOutcome, WorkerError
from app.inference.worker_pool.records import _Slot, _Ticket

log = logging.getLogger("app.inference.worker_pool")  # the pool's one logger, whichever module writes

# Error classes a worker may send back by name; anything else arrives as a WorkerError.
_DOMAIN_ERRORS: dict[str, type[Exception]] = {
    name: getattr(errors, name) for name in errors.__all__ if isinstance(getattr(errors, name), type)
}


class JobQueue:
    """Submitting, waiting for a worker, dispatching, answering and expiring jobs (the package docstring)."""

    # the pool's (WorkerPool.__init__)
    queue_size: int
    counters: dict[str, int]
    _slots: list[_Slot]
    _pending: deque[_Ticket]
    _lock: threading.Lock
    _ids: Any
    _draining: bool
    _avg_run_s: float

    def submit(self, job: Any, timeout_s: float, request_id: str = "") -> _Ticket:
        now = time.monotonic()
        with self._lock:
            if self._draining:
                self.counters["rejected"] += 1
                raise Overloaded("the service is shutting down; retry on another instance", retry_after_s=5)
            free = sum(1 for s in self._slots if s.state == "ready" and s.ticket is None)
            if len(self._pending) >= self.queue_size + free:
                self.counters["rejected"] += 1
                raise Overloaded(f"all {len(self._slots)} workers are busy and {len(self._pending)} jobs are "
                                 "waiting (the queue is full); retry later", retry_after_s=self._retry_after())
            ticket = _Ticket(next(self._ids), job, request_id, now + timeout_s, now)
            self._pending.append(ticket)
            self.counters["submitted"] += 1
        self._wake()
        return ticket

    def cancel(self, ticket: _Ticket) -> None:
        """The caller gave up: a waiting job is removed (never run); a running one's result is discarded."""
        with self._lock:
            if ticket.state == "pending":
                try:
                    self._pending.remove(ticket)
                except ValueError:
                    pass
                self.counters["dropped"] += 1
            ticket.state = "cancelled"
        ticket.future.cancel()

    async def run(self, job: Any, timeout_s: float, request_id: str = "") -> PoolOutcome:
        """Submit and await; raises Overloaded, JobTimeout, PoisonInput or the job's domain error."""
        ticket = self.submit(job, timeout_s, request_id)
        try:
            return await asyncio.wait_for(asyncio.wrap_future(ticket.future), timeout_s)
        except asyncio.TimeoutError:
            was = ticket.state
            self.cancel(ticket)
            if was == "pending":
                raise JobTimeout(f"no worker was free within the {timeout_s:g} s timeout; the job was dropped "
                                 "and will not run") from None
            raise JobTimeout(f"the job did not finish within the {timeout_s:g} s timeout; its result will be "
                             "discarded") from None
        except asyncio.CancelledError:
            self.cancel(ticket)
            raise

    def _retry_after(self) -> int:
        waiting = len(self._pending) + 1
        return int(min(60, max(1, math.ceil(waiting * self._avg_run_s / len(self._slots)))))

    def _dispatch(self) -> None:
        while True:
            with self._lock:
                slot = next((s for s in self._slots if s.state == "ready" and s.ticket is None), None)
                if slot is None or not self._pending:
                    return
                ticket = self._pending.popleft()
                ticket.state, ticket.started = "running", time.monotonic()
                slot.state, slot.ticket = "busy", ticket
            if ticket.payload is None:
                try:
                    ticket.payload = bytes(ForkingPickler.dumps(
                        (ticket.id, ticket.deadline, ticket.request_id, ticket.job)))
                except Exception as exc:  # an unpicklable job is a bug in the caller
                    with self._lock:
                        slot.state, slot.ticket = "ready", None
                    ticket.resolve(exc=WorkerError(f"the job cannot be sent to a worker: {exc}"))
                    continue
                ticket.job = None  # one copy of the upload bytes is enough: the payload holds them
            try:
                slot.conn.send_bytes(ticket.payload)
            except (OSError, ValueError):
                pass  # the worker died: its sentinel fires and the ticket fails as crashed

    def _handle(self, slot: _Slot, msg: tuple) -> None:
        kind = msg[0]
        if kind == "ready":
            with self._lock:
                slot.state, slot.pid, slot.failures, slot.error = "ready", msg[1], 0, None
            log.info("worker %d ready", slot.index, extra={"worker_pid": msg[1]})
            return
        if kind == "failed":
            with self._lock:
                slot.error = msg[1]
            log.error("worker %d failed to start: %s", slot.index, msg[1], extra={"traceback": msg[2]})
            return
        with self._lock:
            ticket, slot.ticket = slot.ticket, None
            if slot.state == "busy":
                slot.state = "ready"
        if ticket is None:
            return
        run_ms = float(msg[2])
        if kind == "ok":
            self._avg_run_s = 0.8 * self._avg_run_s + 0.2 * run_ms / 1000
            self.counters["completed"] += 1
            queue_ms = ((ticket.started or ticket.submitted) - ticket.submitted) * 1000
            ticket.resolve(PoolOutcome(msg[3], queue_ms, run_ms, slot.pid or 0))
        elif kind == "expired":
            self.counters["expired"] += 1
            ticket.resolve(exc=JobTimeout("the job reached a worker after its deadline and was dropped"))
        elif kind == "error":
            self.counters["failed"] += 1
            name, text, retry = msg[3], msg[4], msg[5]
            cls = _DOMAIN_ERRORS.get(name)
            if cls is Overloaded:
                exc: BaseException = Overloaded(text, retry_after_s=retry or 1)
            elif cls is not None:
                exc = cls(text)
            else:
                exc = WorkerError(f"{name}: {text}")
            ticket.resolve(exc=exc)
        else:
            self.counters["failed"] += 1
            ticket.resolve(exc=WorkerError(f"the job failed in the worker: {msg[3]}"))

    def _after_crash(self, ticket: _Ticket, crash: str, retry: bool) -> None:
        """The worker running ``ticket`` died. Inference is idempotent: the first time, the job goes back to
        the head of the queue for another worker (the replacement, or any idle one); a job that kills a
        second worker is a poison input and fails for good."""
        ticket.crashes.append(crash)
        if len(ticket.crashes) >= 2:
            self.counters["poisoned"] += 1
            log.error("poison input: request %s killed two workers (%s)", ticket.request_id, "; ".join(ticket.crashes))
            ticket.resolve(exc=PoisonInput(
                f"this request killed two workers in a row ({'; then '.join(ticket.crashes)}); it is treated as "
                "a poison input and is not retried again. Other requests are not affected"))
            return
        with self._lock:
            requeue = retry and ticket.state == "running"
            if requeue:
                ticket.state, ticket.started = "pending", None
                self._pending.appendleft(ticket)  # it was accepted: no queue limit applies to it again
                self.counters["retried"] += 1
        if requeue:
            log.warning("the worker running request %s died (%s); retrying the job once on another worker",
                        ticket.request_id, crash)
            return
        # Not retried: the service is stopping with no worker left for it (killed at the end of the grace
        # period, or dead on its own), or the caller gave up and nobody reads this. Another instance can
        # answer it: 503 with Retry-After, as for every job that the stop leaves unanswered.
        ticket.resolve(exc=Overloaded(f"the service stopped before this request was answered (the worker "
                                      f"running it: {crash}); retry", retry_after_s=5))

    def _fail_pending(self, why: str) -> None:
        with self._lock:
            waiting = list(self._pending)
            self._pending.clear()
        for t in waiting:
            t.resolve(exc=Overloaded(why, retry_after_s=5))

    def _expire_pending(self) -> None:
        now = time.monotonic()
        with self._lock:
            expired = [t for t in self._pending if t.deadline <= now]
            for t in expired:
                self._pending.remove(t)
                t.state = "cancelled"
                self.counters["dropped"] += 1
        for t in expired:
            t.resolve(exc=JobTimeout("no worker was free before the request timed out; the job was dropped "
                                     "and will not run"))
