"""Test-only job hooks for the worker pool (never used by the service itself).

:func:`sleepy_execute` runs the real :func:`app.inference.jobs.execute` after sleeping for the number
of seconds a request id names (``...sleep=2.5...``), so tests can make one chosen request slow; it is
passed to ``create_app(executor=...)`` and pickled by name into the spawned workers.
"""

from __future__ import annotations

import re
import time

from app.inference import jobs
from app.services.jsonlog import request_id_var


def sleepy_execute(pipeline, job):
    m = re.search(r"sleep=([0-9.]+)", request_id_var.get() or "")
    if m:
        time.sleep(float(m.group(1)))
    return jobs.execute(pipeline, job)
