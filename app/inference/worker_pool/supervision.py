"""Process supervision: the monitor thread that starts each worker process, does all pipe I/O, watches
their sentinels, replaces a dead worker (with a back-off while it keeps failing to start) and stops them.
:class:`Supervision` is one side of :class:`~app.inference.worker_pool.pool.WorkerPool`: the state it uses
is the pool's, made in ``WorkerPool.__init__`` and guarded by its lock."""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from multiprocessing import resource_tracker
from multiprocessing.connection import wait
from multiprocessing.reduction import ForkingPickler
from typing import TYPE_CHECKING, Any

from app.inference.worker_pool.records import _Slot, _Ticket
from app.inference.worker_process import SHUTDOWN_SIGNALS, worker_main

if TYPE_CHECKING:
    from collections import deque

log = logging.getLogger("app.inference.worker_pool")  # the pool's one logger, whichever module writes

_RESTART_BACKOFF_S = (0.0, 1.0, 2.0, 5.0, 10.0, 30.0)


class Supervision:
    """The workers' lifecycle: start, drain, stop, and the monitor's rounds (the package docstring)."""

    # the pool's (WorkerPool.__init__)
    counters: dict[str, int]
    _ctx: Any
    _spec_blob: bytes
    _worker_env: dict[str, str]
    _slots: list[_Slot]
    _pending: deque[_Ticket]
    _lock: threading.Lock
    _wake_r: int
    _wake_w: int
    _thread: threading.Thread | None
    _stopping: bool
    _draining: bool
    _stop_deadline: float

    def start(self) -> None:
        """Starts the monitor thread, which starts the workers (see the package docstring on signals)."""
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

    def _restart_due(self) -> None:
        now = time.monotonic()
        with self._lock:
            due = [s for s in self._slots if s.process is None and s.restart_at is not None and s.restart_at <= now]
        for slot in due:
            self._spawn(slot)
