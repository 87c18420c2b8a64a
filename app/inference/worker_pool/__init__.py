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

Modules: ``interface`` (the spec, outcomes, status and WorkerError every job runner shares), ``records``
(a job's ticket, a worker's slot), ``job_queue`` and ``supervision`` (the two sides of the pool) and
``pool`` (:class:`WorkerPool`, which holds their state). The worker's own side is
:mod:`app.inference.worker_process`.
"""

from app.inference.worker_pool.interface import PoolOutcome, PoolStatus, WorkerError, WorkerSpec, WorkerStatus
from app.inference.worker_pool.pool import WorkerPool

__all__ = ["PoolOutcome", "PoolStatus", "WorkerError", "WorkerPool", "WorkerSpec", "WorkerStatus"]
