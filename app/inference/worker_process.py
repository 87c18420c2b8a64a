"""What runs inside each worker process of :mod:`app.inference.worker_pool`.

Nothing heavy is imported at the top of this module, because the spawned process imports it before it
runs :func:`worker_main`: the thread limits (:func:`app.inference.cpu_budget.thread_environment`) must
be in the environment before numpy, OpenCV and torch load. For the same reason the parent sends the
:class:`~app.inference.worker_pool.WorkerSpec` pickled, and it is unpickled (which imports the job code)
only once the limits are set.

Signals: the parent alone decides when a worker stops. systemd's default stop and Ctrl-C signal the
whole process group, so a worker does not act on a SIGTERM or SIGINT that another process sent; it
exits when the parent sends ``None``, when the parent terminates or kills it, or on its own within a
second of the parent's death.
"""

from __future__ import annotations

import logging
import os
import pickle
import signal
import threading
import time
import traceback
from typing import Any

#: How often a worker checks that its parent still lives.
PARENT_CHECK_S = 0.5
SHUTDOWN_SIGNALS = (signal.SIGTERM, signal.SIGINT)


def _obey_only_the_parent(parent_pid: int) -> None:
    """SIGTERM and SIGINT stay blocked in every thread (the parent spawned this process with them blocked,
    and threads inherit the mask), so none arrives as an asynchronous signal; one thread takes them with
    ``sigwaitinfo``, which names the sender. The parent's (``Process.terminate``, which multiprocessing
    also sends to its daemon children when the parent exits) ends this process; a signal that the
    whole process group got is ignored, the parent has it too and decides."""
    signal.pthread_sigmask(signal.SIG_BLOCK, SHUTDOWN_SIGNALS)

    def take() -> None:
        while True:
            info = signal.sigwaitinfo(SHUTDOWN_SIGNALS)
            if info.si_pid == parent_pid:
                os._exit(128 + info.si_signo)

    threading.Thread(target=take, name="tw-signals", daemon=True).start()


def _exit_with_parent(parent_pid: int) -> None:
    """A daemon thread: when the parent dies (SIGKILL, OOM kill), this process is re-parented; exit then,
    so that no worker outlives the server."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_CHECK_S)
        os._exit(0)

    threading.Thread(target=watch, name="tw-parent-watch", daemon=True).start()


def _process_age_s() -> float:
    """Seconds since this process was created (/proc: the kernel's start time, 10-ms ticks)."""
    try:
        start_ticks = int(open("/proc/self/stat").read().rsplit(")", 1)[1].split()[19])
        uptime_s = float(open("/proc/uptime").read().split()[0])
        return uptime_s - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def worker_main(conn, index: int, spec_blob: bytes, env: dict[str, str], parent_pid: int | None = None) -> None:
    """The worker's life: limits, ``spec.setup`` once, "ready", then one ``spec.execute`` per job.

    ``parent_pid`` None runs the loop in the calling thread without the process-wide parts (signals, the
    parent watch, the environment and the thread limits), as the in-process test does."""
    in_process = parent_pid is None
    t_main = time.perf_counter()
    if not in_process:
        _obey_only_the_parent(parent_pid)
        _exit_with_parent(parent_pid)
        os.environ.update(env)
    spec = pickle.loads(spec_blob)  # imports the app's modules (and numpy) the spec refers to
    t_spec = time.perf_counter()

    from app.inference.cpu_budget import limit_threads
    from app.services import jsonlog

    jsonlog.configure(spec.log_level)
    wlog = logging.getLogger("app.worker")
    try:
        t0 = time.perf_counter()
        if not in_process:
            limit_threads(spec.threads)  # imports torch and OpenCV
        t_limits = time.perf_counter()
        state = spec.setup(spec.store, spec.warmup)
        now = time.perf_counter()
        # Where a worker's start-up went, from the moment its process was created.
        wlog.info("worker %d ready", index, extra={
            "since_process_start_ms": round(_process_age_s() * 1000), "interpreter_ms": round(
                (_process_age_s() - (now - t_main)) * 1000), "spec_imports_ms": round((t_spec - t_main) * 1000, 1),
            "torch_opencv_import_ms": round((t_limits - t0) * 1000, 1),
            "setup_ms": round((now - t_limits) * 1000, 1), "threads": spec.threads})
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
        reply = _run_one(spec, state, job_id, request_id, job)
        try:
            conn.send(reply)
        except (TypeError, AttributeError, ValueError, pickle.PicklingError) as exc:  # an unpicklable result
            conn.send(("internal", job_id, reply[2], f"the result cannot be sent back: {exc}"))
    if not in_process:
        # Nothing is left to clean up, and the interpreter's own finalisation (torch's and OpenCV's native
        # state) takes a second or more on a busy machine, which a stop would wait for.
        logging.shutdown()
        os._exit(0)


def _run_one(spec, state, job_id: int, request_id: str, job: Any) -> tuple:
    """One job, as the reply the parent expects: ok, a domain error by class name, or internal (a bug)."""
    from app import errors
    from app.services import jsonlog

    token = jsonlog.request_id_var.set(request_id or None)
    t0 = time.perf_counter()
    try:
        result = spec.execute(state, job)
        return ("ok", job_id, (time.perf_counter() - t0) * 1000, result)
    except errors.TeleWideError as exc:
        return ("error", job_id, (time.perf_counter() - t0) * 1000, type(exc).__name__, str(exc),
                getattr(exc, "retry_after_s", None))
    except errors.RigError as exc:
        return ("error", job_id, (time.perf_counter() - t0) * 1000, "RigError", str(exc), None)
    except Exception as exc:
        logging.getLogger("app.worker").exception("job %s failed", job_id)
        return ("internal", job_id, (time.perf_counter() - t0) * 1000, f"{type(exc).__name__}: {exc}")
    finally:
        jsonlog.request_id_var.reset(token)
