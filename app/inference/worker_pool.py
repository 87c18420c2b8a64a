"""A pool of worker processes that each load the models once and run one job at a time.

Design:

* N processes (``spawn`` by default: a clean interpreter, no torch state inherited), each with a duplex
  pipe. A worker (:mod:`app.inference.worker_process`) sets its thread limits, calls ``spec.setup`` once
  (load and verify the model store, a cheap warm-up), says "ready", then answers jobs with
  ``spec.execute`` (:func:`app.inference.jobs.execute` in production).
* The parent keeps a bounded FIFO of waiting jobs. ``submit`` refuses a job at once with
  :class:`Overloaded` when ``queue_size`` jobs are already waiting for a worker.
* One monitor thread in the parent does all pipe I/O and starts every worker: it hands the oldest
  waiting job to an idle worker, reads results, and watches each process's sentinel. The event loop
  never blocks on a pipe or on torch; it awaits an ``asyncio`` view of a ``concurrent.futures.Future``
  that the thread fills.
* Every job carries a deadline. A job whose caller gave up (timeout, disconnect) is removed from the
  queue, and a job that reaches a worker after its deadline is skipped there too, so an expired job is
  never run late.
* A worker that dies (OOM kill, SIGKILL, segfault) is replaced; :attr:`WorkerPool.ready` is False until
  the replacement has loaded its models. Inference is idempotent, so the job it was running goes back
  to the head of the queue and runs once more on another (fresh) worker. A job that kills that worker
  too is a poison input: it fails with :class:`PoisonInput` and is not retried again.
* Domain errors raised in a worker come back as the same class, so a 422 from the engine stays a 422.
* Stopping: :meth:`drain` stops taking work (new jobs get Overloaded, dead workers are not replaced)
  while the accepted jobs finish; :meth:`stop` then lets each worker finish its job (up to a grace
  period) and ends them. A worker acts only on its parent's SIGTERM, so a signal to the whole process
  group (systemd's default stop, Ctrl-C) stops only the server, which decides; the monitor thread starts
  workers with SIGTERM and SIGINT blocked, so that one arriving while a worker boots cannot kill it.

Deadlines use ``time.monotonic()``, which Linux shares across the processes of one host.
"""

from __future__ import annotations

import asyncio
import functools
import itertools
import logging
import math
import os
import pickle
import signal
import threading
import time
from collections import deque
from concurrent.futures import Future, InvalidStateError
from dataclasses import dataclass, field
from multiprocessing import resource_tracker
from multiprocessing.connection import wait
from multiprocessing.reduction import ForkingPickler
from typing import TYPE_CHECKING, Any, Callable

from app import errors
from app.errors import JobTimeout, Overloaded, PoisonInput
from app.inference import jobs
from app.inference.cpu_budget import thread_environment
from app.inference.worker_process import SHUTDOWN_SIGNALS, worker_main

if TYPE_CHECKING:
    from app.settings import Settings

log = logging.getLogger(__name__)

# Error classes a worker may send back by name; anything else arrives as a WorkerError.
_DOMAIN_ERRORS: dict[str, type[Exception]] = {
    name: getattr(errors, name) for name in errors.__all__ if isinstance(getattr(errors, name), type)
}

_RESTART_BACKOFF_S = (0.0, 1.0, 2.0, 5.0, 10.0, 30.0)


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


# -- the parent side ------------------------------------------------------------------------------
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


class WorkerPool:
    """See the module docstring. Use :meth:`start`, then :meth:`run` (async) or :meth:`submit`."""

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

    # -- lifecycle ----------------------------------------------------------------------------------
    def start(self) -> None:
        """Starts the monitor thread, which starts the workers (see the module docstring on signals)."""
        if self._thread is not None:
            raise RuntimeError("the pool is already started")
        self._thread = threading.Thread(target=self._loop, name="tw-pool-monitor", daemon=True)
        self._thread.start()

    def drain(self) -> None:
        """Stop taking work: new jobs get Overloaded, a worker that dies is not replaced and :attr:`ready`
        is False, while the jobs already accepted (running or waiting) still run. :meth:`stop` ends it."""
        with self._lock:
            self._draining = True
        self._wake()

    def abandon(self) -> None:
        """The stop's grace period is over (see :class:`app.services.inference.JobRunner`): the workers are
        killed now, so each job still running is answered Overloaded, and each one waiting too."""
        self.stop(0.0)

    def stop(self, grace_s: float = 10.0) -> None:
        """Workers finish the job they run (up to ``grace_s``), waiting jobs get Overloaded, workers still
        starting are killed at once (they hold no job), then all exit."""
        with self._lock:
            if self._stopping:
                return
            self._stopping = self._draining = True
            self._stop_deadline = time.monotonic() + grace_s
        self._fail_pending("the service is shutting down")
        self._wake()
        if self._thread is not None:
            self._thread.join(grace_s + 10)
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass

    # -- jobs ---------------------------------------------------------------------------------------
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

    # -- introspection --------------------------------------------------------------------------------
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

    # -- internals ------------------------------------------------------------------------------------
    def _retry_after(self) -> int:
        waiting = len(self._pending) + 1
        return int(min(60, max(1, math.ceil(waiting * self._avg_run_s / len(self._slots)))))

    def _wake(self) -> None:
        try:
            os.write(self._wake_w, b"x")
        except (BlockingIOError, OSError):
            pass  # already awake, or closed

    def _spawn(self, slot: _Slot) -> None:
        parent_conn, child_conn = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(target=worker_main, name=f"tw-worker-{slot.index}", daemon=True,
                                 args=(child_conn, slot.index, self._spec_blob, self._worker_env, os.getpid()))
        # The worker inherits this thread's signal mask through fork and exec: started with SIGTERM and
        # SIGINT blocked, it cannot die of a group signal, not even while it boots (see worker_process).
        if self._ctx.get_start_method() != "fork":
            # The first spawn starts multiprocessing's resource tracker (again, if it died), and that
            # *unblocks* SIGTERM and SIGINT in the calling thread afterwards: the worker spawned next
            # booted with them deliverable, and a group Ctrl-C in its first few hundred ms killed it
            # (KeyboardInterrupt in `site`). Started here first, the tracker leaves the mask alone below.
            resource_tracker.ensure_running()
        signal.pthread_sigmask(signal.SIG_BLOCK, SHUTDOWN_SIGNALS)
        proc.start()
        child_conn.close()
        with self._lock:
            slot.process, slot.conn, slot.pid, slot.eof = proc, parent_conn, proc.pid, False
            slot.state, slot.ticket, slot.restart_at = "starting", None, None
        log.info("worker %d starting", slot.index, extra={"worker_pid": proc.pid})

    def _loop(self) -> None:
        state = {"stop_sent": False}
        while True:
            try:
                if self._step(state):
                    return
            except Exception:  # a bug here must not leave every request hanging until its timeout
                log.exception("worker pool monitor error; continuing")
                time.sleep(0.1)

    def _step(self, state: dict[str, bool]) -> bool:
        """One round of the monitor: returns True when the pool has stopped."""
        with self._lock:
            stopping = self._stopping
            live = [s for s in self._slots if s.process is not None]
        if stopping:
            if not state["stop_sent"]:
                for s in live:
                    if s.state == "starting":
                        s.process.kill()  # still loading: it holds no job, and would only exit after its setup
                    else:
                        self._send(s, None)
                state["stop_sent"] = True
            if not live:
                return True
            if time.monotonic() > self._stop_deadline and not state.get("killed"):
                for s in live:
                    s.process.kill()
                state["killed"] = True
        waitables: dict[Any, tuple[str, _Slot]] = {}
        for s in live:
            if not s.eof:  # a closed pipe stays readable: waiting on it would spin until the process is gone
                waitables[s.conn] = ("msg", s)
            waitables[s.process.sentinel] = ("exit", s)
        try:
            ready = wait([self._wake_r, *waitables], timeout=self._next_timer())
        except OSError:
            ready = []
        if self._wake_r in ready:
            try:
                os.read(self._wake_r, 65536)
            except OSError:
                pass
        for obj in ready:
            kind, slot = waitables.get(obj, ("", None))
            if kind == "msg":
                self._drain(slot)
        for obj in ready:
            kind, slot = waitables.get(obj, ("", None))
            if kind == "exit":
                self._drain(slot)
                self._on_exit(slot)
        if not stopping:
            self._expire_pending()
            if not self._draining:
                self._restart_due()
            self._dispatch()
        return False

    def _next_timer(self) -> float:
        now = time.monotonic()
        with self._lock:
            times = [t.deadline for t in self._pending]
            times += [s.restart_at for s in self._slots if s.process is None and s.restart_at is not None]
            if self._stopping and self._stop_deadline > now:
                times.append(self._stop_deadline)
        return max(0.0, min(times) - now) + 0.001 if times else 1.0

    def _send(self, slot: _Slot, msg: Any) -> bool:
        try:
            slot.conn.send_bytes(ForkingPickler.dumps(msg))
            return True
        except (OSError, ValueError):
            return False  # the worker is dying; its sentinel reports it

    def _drain(self, slot: _Slot) -> None:
        conn = slot.conn
        if conn is None:
            return
        while True:
            try:
                if not conn.poll():
                    return
                msg = conn.recv()
            except (EOFError, OSError):
                slot.eof = True
                return
            self._handle(slot, msg)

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

    def _on_exit(self, slot: _Slot) -> None:
        proc = slot.process
        proc.join(timeout=1.0)
        code = proc.exitcode
        how = f"signal {signal.Signals(-code).name}" if code is not None and code < 0 else f"exit code {code}"
        with self._lock:
            ticket, slot.ticket = slot.ticket, None
            was_ready = slot.state in ("ready", "busy")
            stopping, draining = self._stopping, self._draining
            slot.process = None
            if slot.conn is not None:
                slot.conn.close()
            slot.conn = None
            slot.state = "stopped" if draining else "dead"
            if not draining:  # while the service stops, a dead worker is not replaced
                slot.failures = 0 if was_ready else slot.failures + 1
                slot.restarts += 1
                self.counters["restarts"] += 1
                delay = _RESTART_BACKOFF_S[min(slot.failures, len(_RESTART_BACKOFF_S) - 1)]
                slot.restart_at = time.monotonic() + delay
                if slot.error is None or was_ready:
                    slot.error = f"worker died with {how}"
            others_alive = any(s.process is not None for s in self._slots)
        if ticket is not None:
            self.counters["crashed"] += 1
            self._after_crash(ticket, f"pid {proc.pid} died with {how}",
                              retry=not stopping and (not draining or others_alive))
        if draining and not others_alive:
            self._fail_pending("the service is shutting down and no worker is left to run this job")
        if not draining:
            log.error("worker %d (pid %s) died with %s; replacing it", slot.index, proc.pid, how)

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

    def _restart_due(self) -> None:
        now = time.monotonic()
        with self._lock:
            due = [s for s in self._slots if s.process is None and s.restart_at is not None and s.restart_at <= now]
        for slot in due:
            self._spawn(slot)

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

