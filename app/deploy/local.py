"""The single-machine host: uvicorn serving :func:`app.main.create_app` with its worker pool, stopped the
way an orchestrator stops it.

    python -m app serve [--host 127.0.0.1] [--port 8000]

On the first SIGTERM or SIGINT, sent to the server alone or to its whole process group (systemd's
default stop, Ctrl-C, Kubernetes), the service drains at once: /readyz answers 503 and new jobs get
503 + Retry-After, while the listener stays open (a client routed here before the load balancer saw the
503 gets an answer, not a refused connection) and the jobs already accepted finish, for up to
``shutdown_grace_s``. Then uvicorn's own shutdown runs: the listener closes, the last answers are sent
and the pool stops its workers. An idle server is gone within a second or so. A second signal stops at
once.

The exit status is 0. uvicorn re-raises a signal it handled once it has shut down, so that the process
dies of it (status -15, or 130 for Ctrl-C); a supervisor reads that as a crash, though the stop was
clean. Here the signal is the request to stop, and stopping as asked is a success.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import signal
import sys
from types import FrameType
from typing import TYPE_CHECKING, Any, Callable, NoReturn

import uvicorn

from app.deploy import record_stop_signals
from app.inference.worker_process import SHUTDOWN_SIGNALS
from app.settings import Settings

if TYPE_CHECKING:
    from fastapi import FastAPI

log = logging.getLogger(__name__)

#: How often the drain looks whether the accepted jobs are done.
DRAIN_POLL_S = 0.05


class GracefulServer(uvicorn.Server):
    """uvicorn with the drain described in the module docstring."""

    def __init__(self, config: uvicorn.Config, app: FastAPI) -> None:
        super().__init__(config)
        self.app = app
        self._loop: asyncio.AbstractEventLoop | None = None
        self._draining = False

    async def serve(self, sockets=None) -> None:
        self._loop = asyncio.get_running_loop()
        await super().serve(sockets)

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        # Not uvicorn's: it records the signal to re-raise it at the end (see the module docstring).
        if self._draining or self._loop is None:
            self.force_exit = self.should_exit  # a second signal: stop now
            self.should_exit = True
            return
        self._draining = True
        log.info("%s received: draining", signal.Signals(sig).name)
        # A signal handler runs between two bytecodes of this thread, perhaps while it holds the pool's
        # lock; the drain therefore runs as an event-loop callback, never inside the handler.
        self._loop.call_soon_threadsafe(self._begin_drain)

    def _begin_drain(self) -> None:
        service = getattr(self.app.state, "service", None)
        if service is None:  # still starting: nothing has been accepted yet
            self.should_exit = True
            return
        service.drain()
        asyncio.ensure_future(self._exit_when_idle(service, self.app.state.settings.shutdown_grace_s))

    async def _exit_when_idle(self, service, grace_s: float) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + grace_s
        while service.in_flight() and loop.time() < deadline:
            await asyncio.sleep(DRAIN_POLL_S)
        left = service.in_flight()
        if left:
            # uvicorn's own shutdown would wait for these connections and then cancel them with a bare
            # 500; answering them first gives each client a 503 with Retry-After instead.
            log.warning("grace period over with %d jobs unfinished; answering them 503 and stopping", left)
            await asyncio.to_thread(service.abandon)
        else:
            log.info("drained; stopping")
        self.should_exit = True


def main(host: str, port: int, log_level: str = "info", executor: Callable[[Any, Any], Any] | None = None,
         stop_signals: list[int] | None = None) -> NoReturn:
    """``python -m app serve``: :func:`serve`, then the end of the process. By then the workers have
    exited and the logs are flushed; the interpreter's finalisation (torch's and OpenCV's native state,
    every module) would only add a second or more of CPU to the stop on a busy machine, so it is skipped."""
    status = serve(host, port, log_level, executor=executor, stop_signals=stop_signals)
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def serve(host: str, port: int, log_level: str = "info", settings: Settings | None = None,
          executor: Callable[[Any, Any], Any] | None = None, stop_signals: list[int] | None = None) -> int:
    """Serve until SIGTERM/SIGINT, drain, stop; 0 after a clean stop (also one asked for during the
    start), 3 when the app failed to start.
    ``executor``: as in :func:`app.main.create_app` (tests wrap jobs with it). ``stop_signals``: from
    :func:`app.deploy.record_stop_signals`, if the caller started recording them before its imports."""
    from app.inference.worker_pool import WorkerPool
    from app.services import jsonlog

    # Until the server below exists, a stop is only recorded (nothing is accepted before the listener
    # opens, so stopping then is clean).
    pending = stop_signals if stop_signals is not None else record_stop_signals()
    settings = settings or Settings()
    jsonlog.configure(settings.log_level)
    # The workers first: each boots (imports torch, loads and verifies the models) while this process
    # imports the web stack and loads its own registry, so that start-up takes the longer of the two
    # instead of their sum. Nothing imported so far loads torch.
    pool = WorkerPool.for_settings(settings, executor)
    pool.start()
    try:
        from app.main import create_app, worker_pool_runner

        app = create_app(settings, runner=worker_pool_runner(started=pool))
        # The backstop for a client that keeps its connection busy after the drain (a slow download, say).
        config = uvicorn.Config(app, host=host, port=port, log_level=log_level,
                                timeout_graceful_shutdown=max(1, math.ceil(settings.shutdown_grace_s)))
        server = GracefulServer(config, app)
        for sig in SHUTDOWN_SIGNALS:  # the server's from now on (uvicorn installs the same while it runs)
            signal.signal(sig, server.handle_exit)
        if pending:
            log.info("%s received during the start: stopping", signal.Signals(pending[0]).name)
            return 0
        server.run()
    finally:
        pool.stop(0.0)  # a no-op after the app's own stop; ends the workers if the app never started
    return 0 if server.started else 3
