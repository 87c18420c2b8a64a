"""A pool of worker processes that each load the models once and run one job at a time.

Design:

* N processes (``spawn`` by default: a clean interpreter, no torch state inherited), each with a duplex
  pipe. A worker calls ``spec.setup`` once (load and verify the model store, warm up), says "ready",
  then answers jobs with ``spec.execute`` (:func:`app.inference.jobs.execute` in production).
* The parent keeps a bounded FIFO of waiting jobs. ``submit`` refuses a job at once with
  :class:`Overloaded` when ``queue_size`` jobs are already waiting for a worker.
* One monitor thread in the parent does all pipe I/O: it hands the oldest waiting job to an idle
  worker, reads results, and watches each process's sentinel. The event loop never blocks on a pipe
  or on torch; it awaits an ``asyncio`` view of a ``concurrent.futures.Future`` that the thread fills.
* Every job carries a deadline. A job whose caller gave up (timeout, disconnect) is removed from the
  queue, and a job that reaches a worker after its deadline is skipped there too, so an expired job is
  never run late.
* A worker that dies (OOM kill, SIGKILL, segfault) fails only the job it was running, with
  :class:`WorkerCrashed`, and is replaced; :attr:`WorkerPool.ready` is False until the replacement has
  loaded and warmed its models.
* Domain errors raised in a worker come back as the same class, so a 422 from the engine stays a 422.

Deadlines use ``time.monotonic()``, which Linux shares across the processes of one host.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import math
import os
import signal
import threading
import time
import traceback
from collections import deque
from concurrent.futures import Future, InvalidStateError
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from multiprocessing.reduction import ForkingPickler
from typing import Any, Callable

from app import errors
from app.errors import JobTimeout, Overloaded, WorkerCrashed
from app.inference import jobs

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

    ``setup`` and ``execute`` must be importable module-level functions (they are pickled by name).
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


# -- the worker process -------------------------------------------------------------------------------
def _worker_main(conn, index: int, spec: WorkerSpec) -> None:
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C goes to the whole process group; the parent decides when workers stop.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    from app.services import jsonlog

    jsonlog.configure(spec.log_level)
    wlog = logging.getLogger("app.worker")
    try:
        import cv2
        import torch

        torch.set_num_threads(spec.threads)
        try:
            torch.set_num_interop_threads(1)
        except RuntimeError:
            pass
        cv2.setNumThreads(spec.threads)
        t0 = time.perf_counter()
        state = spec.setup(spec.store, spec.warmup)
        wlog.info("worker %d ready", index, extra={"setup_ms": round((time.perf_counter() - t0) * 1000, 1)})
    except BaseException as exc:  # report why, then exit: the parent restarts with a backoff
        conn.send(("failed", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
        return
    conn.send(("ready", os.getpid()))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            break  # the parent is gone
        if msg is None:
            break
        job_id, deadline, request_id, job = msg
        if time.monotonic() > deadline:
            conn.send(("expired", job_id, 0.0))
            continue
        token = jsonlog.request_id_var.set(request_id or None)
        t0 = time.perf_counter()
        try:
            result = spec.execute(state, job)
            reply = ("ok", job_id, (time.perf_counter() - t0) * 1000, result)
        except errors.TeleWideError as exc:
            reply = ("error", job_id, (time.perf_counter() - t0) * 1000, type(exc).__name__, str(exc),
                     getattr(exc, "retry_after_s", None))
        except errors.RigError as exc:
            reply = ("error", job_id, (time.perf_counter() - t0) * 1000, "RigError", str(exc), None)
        except Exception as exc:
            wlog.exception("job %s failed", job_id)
            reply = ("internal", job_id, (time.perf_counter() - t0) * 1000, f"{type(exc).__name__}: {exc}")
        finally:
            jsonlog.request_id_var.reset(token)
        try:
            conn.send(reply)
        except (TypeError, AttributeError, ValueError) as exc:  # an unpicklable result is a bug
            conn.send(("internal", job_id, reply[2], f"the result cannot be sent back: {exc}"))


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

    def resolve(self, value: Any = None, exc: BaseException | None = None) -> None:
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


class WorkerPool:
    """See the module docstring. Use :meth:`start`, then :meth:`run` (async) or :meth:`submit`."""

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
        self._slots = [_Slot(i) for i in range(workers)]
        self._pending: deque[_Ticket] = deque()
        self._lock = threading.Lock()
        self._ids = itertools.count(1)
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._stop_deadline = 0.0
        self._avg_run_s = 1.0
        self.counters: dict[str, int] = {k: 0 for k in (
            "submitted", "completed", "failed", "crashed", "rejected", "expired", "dropped", "restarts")}

    # -- lifecycle ----------------------------------------------------------------------------------
    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError("the pool is already started")
        for slot in self._slots:
            self._spawn(slot)
        self._thread = threading.Thread(target=self._loop, name="tw-pool-monitor", daemon=True)
        self._thread.start()

    def stop(self, grace_s: float = 10.0) -> None:
        """Workers finish the job they run (up to ``grace_s``), waiting jobs get Overloaded, then exit."""
        with self._lock:
            if self._stopping:
                return
            self._stopping = True
            self._stop_deadline = time.monotonic() + grace_s
            waiting = list(self._pending)
            self._pending.clear()
        for t in waiting:
            t.resolve(exc=Overloaded("the service is shutting down", retry_after_s=5))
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
            if self._stopping:
                raise Overloaded("the service is shutting down", retry_after_s=5)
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
        """Submit and await; raises Overloaded, JobTimeout, WorkerCrashed or the job's domain error."""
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
            return not self._stopping and all(s.state in ("ready", "busy") for s in self._slots)

    def status(self) -> PoolStatus:
        with self._lock:
            workers = tuple(WorkerStatus(s.index, s.pid, s.state, s.ticket.request_id if s.ticket else None,
                                         s.restarts, s.error) for s in self._slots)
            return PoolStatus(workers, len(self._pending), self.queue_size,
                              sum(1 for s in self._slots if s.state == "busy"),
                              not self._stopping and all(w.state in ("ready", "busy") for w in workers),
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
        proc = self._ctx.Process(target=_worker_main, args=(child_conn, slot.index, self.spec),
                                 name=f"tw-worker-{slot.index}", daemon=True)
        proc.start()
        child_conn.close()
        with self._lock:
            slot.process, slot.conn, slot.pid = proc, parent_conn, proc.pid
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
                    self._send(s, None)
                state["stop_sent"] = True
            if not live:
                return True
            if time.monotonic() > self._stop_deadline:
                for s in live:
                    s.process.kill()
        waitables: dict[Any, tuple[str, _Slot]] = {}
        for s in live:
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
            self._restart_due()
            self._dispatch()
        return False

    def _next_timer(self) -> float:
        now = time.monotonic()
        with self._lock:
            times = [t.deadline for t in self._pending]
            times += [s.restart_at for s in self._slots if s.process is None and s.restart_at is not None]
            if self._stopping:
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
            stopping = self._stopping
            slot.process = None
            if slot.conn is not None:
                slot.conn.close()
            slot.conn = None
            slot.state = "stopped" if stopping else "dead"
            if not stopping:
                slot.failures = 0 if was_ready else slot.failures + 1
                slot.restarts += 1
                self.counters["restarts"] += 1
                delay = _RESTART_BACKOFF_S[min(slot.failures, len(_RESTART_BACKOFF_S) - 1)]
                slot.restart_at = time.monotonic() + delay
                if slot.error is None or was_ready:
                    slot.error = f"worker died with {how}"
        if ticket is not None:
            self.counters["crashed"] += 1
            after = ("the service is stopping" if stopping else
                     "the worker is being replaced and other requests are not affected")
            ticket.resolve(exc=WorkerCrashed(
                f"the worker running this request (pid {proc.pid}) died with {how}; the request is lost, {after}"))
        if not stopping:
            log.error("worker %d (pid %s) died with %s; replacing it", slot.index, proc.pid, how)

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
            try:
                payload = ForkingPickler.dumps((ticket.id, ticket.deadline, ticket.request_id, ticket.job))
            except Exception as exc:  # an unpicklable job is a bug in the caller
                with self._lock:
                    slot.state, slot.ticket = "ready", None
                ticket.resolve(exc=WorkerError(f"the job cannot be sent to a worker: {exc}"))
                continue
            ticket.job = None  # the worker has its own copy now; free the upload bytes here
            try:
                slot.conn.send_bytes(payload)
            except (OSError, ValueError):
                pass  # the worker died: its sentinel fires and the ticket fails as crashed

