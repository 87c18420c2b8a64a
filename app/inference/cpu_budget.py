"""How many CPUs this process may really use, and the thread limits of a worker that follow from it.

``os.cpu_count()`` is the machine's core count. A process pinned with ``taskset`` or a cpuset, a
container with a CPU quota (Kubernetes ``resources.limits.cpu``) or a Ray replica gets less, and a
worker that starts one thread per machine core there runs more threads than it has CPUs.

Three thread pools live in a worker: torch's (libgomp), OpenCV's (pthreads) and the BLAS that numpy
and scipy bundle (OpenBLAS). Each one sized to the machine and each one spin-waiting between parallel
regions is what makes a request several times slower when another process takes one of the cores:
the spinning threads burn the time slices the working thread needs, and a parallel region waits for
its slowest thread. :func:`thread_environment` therefore gives torch and OpenCV the worker's share of
the CPUs, BLAS one thread (the pipeline's BLAS work is a few tiny least-squares fits), and tells every
pool to sleep instead of spinning when it has no work.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

PROC_SELF_CGROUP = Path("/proc/self/cgroup")
PROC_SELF_MOUNTINFO = Path("/proc/self/mountinfo")


def affinity_cpus() -> int:
    """CPUs the scheduler may run this process on (taskset, cpuset), not the machine's count."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def _mounts(mountinfo: Path) -> list[tuple[str, str, str, set[str]]]:
    """(root, mount point, fs type, super options) of every mount in a mountinfo file."""
    out = []
    try:
        lines = mountinfo.read_text().splitlines()
    except OSError:
        return out
    for line in lines:
        left, sep, right = line.partition(" - ")
        if not sep:
            continue
        fields, tail = left.split(), right.split()
        if len(fields) < 5 or len(tail) < 3:
            continue
        out.append((fields[3], fields[4], tail[0], set(tail[2].split(","))))
    return out


def _cgroup_dirs(mount_root: str, mount_point: str, path: str) -> list[Path]:
    """The folders of a cgroup ``path`` (as /proc/self/cgroup names it) and of its ancestors, under a
    mount whose root is ``mount_root`` (``/`` on a host, the container's own cgroup inside one)."""
    rel = path
    if mount_root != "/" and (path == mount_root or path.startswith(mount_root.rstrip("/") + "/")):
        rel = path[len(mount_root.rstrip("/")):]
    parts = [p for p in rel.split("/") if p]
    return [Path(mount_point, *parts[:i]) for i in range(len(parts), -1, -1)]


def _read_quota_v2(folder: Path) -> float | None:
    try:
        quota, period = (folder / "cpu.max").read_text().split()[:2]
    except (OSError, ValueError):
        return None
    return None if quota == "max" else int(quota) / int(period)


def _read_quota_v1(folder: Path) -> float | None:
    try:
        quota = int((folder / "cpu.cfs_quota_us").read_text())
        period = int((folder / "cpu.cfs_period_us").read_text())
    except (OSError, ValueError):
        return None
    return None if quota <= 0 or period <= 0 else quota / period


def cgroup_cpu_quota(cgroup: Path = PROC_SELF_CGROUP, mountinfo: Path = PROC_SELF_MOUNTINFO) -> float | None:
    """The CPU quota of this process's cgroup in CPUs (e.g. 1.5), the tightest along its ancestors, from
    cgroup v2's ``cpu.max`` or v1's ``cpu.cfs_quota_us``; None when there is none or no cgroup fs."""
    try:
        entries = [line.split(":", 2) for line in cgroup.read_text().splitlines() if line.count(":") >= 2]
    except OSError:
        return None
    mounts = _mounts(mountinfo)
    limits: list[float] = []
    for _, controllers, path in entries:
        if controllers == "":  # v2: "0::/path"
            for root, point, fstype, _ in mounts:
                if fstype == "cgroup2":
                    limits += [q for d in _cgroup_dirs(root, point, path) if (q := _read_quota_v2(d)) is not None]
        elif "cpu" in controllers.split(","):  # v1: "4:cpu,cpuacct:/path"
            for root, point, fstype, options in mounts:
                if fstype == "cgroup" and "cpu" in options:
                    limits += [q for d in _cgroup_dirs(root, point, path) if (q := _read_quota_v1(d)) is not None]
    return min(limits) if limits else None


def available_cpus() -> int:
    """Whole CPUs this process may use: its affinity, capped by the cgroup quota rounded down (at least
    1). Rounded down because a process that runs more threads than its quota is throttled for the rest
    of every CFS period, which stalls all of its threads at once."""
    n = affinity_cpus()
    quota = cgroup_cpu_quota()
    if quota is not None:
        n = min(n, max(1, math.floor(quota)))
    return n


def threads_per_worker(workers: int, cpus: int | None = None) -> int:
    """torch/OpenCV threads for each of ``workers`` processes: an equal share of the available CPUs, so
    that workers x threads never exceeds them (at least one thread each)."""
    cpus = available_cpus() if cpus is None else cpus
    return max(1, cpus // max(1, workers))


#: Wait policies an operator may have chosen (e.g. spinning on a dedicated machine); kept when set.
_WAIT_DEFAULTS = {
    "OMP_WAIT_POLICY": "PASSIVE",
    "OPENCV_THREAD_POOL_ACTIVE_WAIT_WORKER": "0",
    "OPENCV_THREAD_POOL_ACTIVE_WAIT_MAIN": "0",
    "OPENCV_THREAD_POOL_ACTIVE_WAIT_PAUSE_LIMIT": "0",
}


def thread_environment(threads: int) -> dict[str, str]:
    """Environment for a worker process, to be set before numpy, OpenCV and torch load (OpenBLAS and
    libgomp read it once, at load time).

    * OMP_NUM_THREADS: torch's intra-op pool (libgomp).
    * OMP_WAIT_POLICY=PASSIVE: a libgomp thread that has finished its part of a parallel region sleeps
      at once instead of spinning, so it does not take the core from a thread that is still working.
    * OPENBLAS/MKL_NUM_THREADS=1: BLAS gets no pool of its own (its work here is tiny least-squares fits)
      and so no spinning threads either.
    * OPENCV_THREAD_POOL_ACTIVE_WAIT_*=0: OpenCV's pthreads pool sleeps instead of busy-waiting.

    The thread counts always come from ``threads``; a wait policy already in the environment is kept.
    """
    env = {key: os.environ.get(key, value) for key, value in _WAIT_DEFAULTS.items()}
    env.update(OMP_NUM_THREADS=str(max(1, int(threads))), OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return env


def limit_threads(threads: int) -> None:
    """Apply the limits inside a process that has started: the environment for libraries not loaded yet
    (their pools read it at load), and the run-time setters of torch, OpenCV and BLAS for those that are."""
    import logging
    import sys

    blas_loaded = "numpy" in sys.modules
    if "torch" in sys.modules and os.environ.get("OMP_WAIT_POLICY") is None:
        logging.getLogger(__name__).warning(
            "torch was loaded before the thread limits: its OpenMP pool keeps the wait policy it started with "
            "(set OMP_WAIT_POLICY=PASSIVE in the environment of this process)")
    os.environ.update(thread_environment(threads))
    import cv2
    import torch

    torch.set_num_threads(threads)
    try:
        torch.set_num_interop_threads(1)  # jobs run one at a time: no inter-op parallelism to use
    except RuntimeError:
        pass  # already set in this process (only possible before the first parallel torch op)
    cv2.setNumThreads(threads)
    if blas_loaded:  # numpy came first, with a BLAS pool sized to the machine: shrink it at run time
        from threadpoolctl import threadpool_limits

        threadpool_limits(1, user_api="blas")
