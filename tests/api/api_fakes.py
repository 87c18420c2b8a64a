"""Test-only job hooks for the worker pool (never used by the service itself).

:func:`sleepy_execute` runs the real :func:`app.inference.jobs.execute`, steered by the request id:

* ``...sleep=2.5...`` sleeps that many seconds first, so tests can make one chosen request slow;
* ``...crash-once...`` kills the worker running it (SIGKILL) the first time the job runs, and runs it
  normally when it is retried (a marker file named after the request id remembers the first time);
* ``...crash-always...`` kills every worker that runs it: a poison input.

It is passed to ``create_app(executor=...)`` and pickled by name into the spawned workers.
"""

from __future__ import annotations

import os
import re
import signal
import tempfile
import time
from pathlib import Path

from app.inference import jobs
from app.services.jsonlog import request_id_var


def crash_marker(request_id: str) -> Path:
    return Path(tempfile.gettempdir()) / f"tw-test-crashed-{request_id}"


def sleepy_execute(pipeline, job):
    rid = request_id_var.get() or ""
    if "crash-always" in rid:
        os.kill(os.getpid(), signal.SIGKILL)
    if "crash-once" in rid and not crash_marker(rid).exists():
        crash_marker(rid).touch()
        os.kill(os.getpid(), signal.SIGKILL)
    m = re.search(r"sleep=([0-9.]+)", rid)
    if m:
        time.sleep(float(m.group(1)))
    return jobs.execute(pipeline, job)
