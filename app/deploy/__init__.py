"""The hosts of the same application: :mod:`app.deploy.local` (uvicorn and the worker pool on one
machine) and :mod:`app.deploy.ray_serve` (Ray Serve, KubeRay)."""

from __future__ import annotations

import signal

from app.inference.worker_process import SHUTDOWN_SIGNALS


def record_stop_signals() -> list[int]:
    """From now on SIGTERM and SIGINT only append themselves to the returned list, until a host installs
    its own handlers and honours what the list holds. A host takes seconds to start (its imports, the
    workers, Ray); a stop asked for meanwhile is as clean as any, and must not end the process with
    SIGTERM's default action (status -15) or a KeyboardInterrupt raised in the middle of an import."""
    received: list[int] = []
    for sig in SHUTDOWN_SIGNALS:
        signal.signal(sig, lambda sig, frame: received.append(sig))
    return received
