"""The CPUs a process may use: affinity, cgroup v2 and v1 quotas read from files laid out as /proc and the
cgroup mounts are (on a host and inside a container), and the worker thread sizing that follows."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from app.inference import cpu_budget


def _fake(tmp_path: Path, cgroup: str, mountinfo: str, files: dict[str, str]) -> tuple[Path, Path]:
    for rel, text in files.items():
        f = tmp_path / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    (tmp_path / "cgroup").write_text(cgroup)
    (tmp_path / "mountinfo").write_text(mountinfo.replace("ROOT", str(tmp_path)))
    return tmp_path / "cgroup", tmp_path / "mountinfo"


def test_v2_quota_on_a_host_takes_the_tightest_ancestor(tmp_path):
    cg, mi = _fake(tmp_path, "0::/kubepods/pod1/ctr\n",
                   "30 25 0:26 / ROOT/sys/fs/cgroup rw,nosuid - cgroup2 cgroup2 rw,nsdelegate\n",
                   {"sys/fs/cgroup/kubepods/cpu.max": "400000 100000\n",
                    "sys/fs/cgroup/kubepods/pod1/cpu.max": "150000 100000\n",
                    "sys/fs/cgroup/kubepods/pod1/ctr/cpu.max": "max 100000\n"})
    assert cpu_budget.cgroup_cpu_quota(cg, mi) == pytest.approx(1.5)


def test_v2_inside_a_container_whose_cgroup_is_the_mount_root(tmp_path):
    cg, mi = _fake(tmp_path, "0::/\n", "30 25 0:26 / ROOT/sys/fs/cgroup ro - cgroup2 cgroup2 rw\n",
                   {"sys/fs/cgroup/cpu.max": "200000 100000\n"})
    assert cpu_budget.cgroup_cpu_quota(cg, mi) == pytest.approx(2.0)


def test_v1_quota_with_a_bind_mounted_root(tmp_path):
    cg, mi = _fake(tmp_path, "4:cpu,cpuacct:/docker/abc\n3:memory:/docker/abc\n",
                   "40 25 0:30 /docker/abc ROOT/sys/fs/cgroup/cpu,cpuacct rw - cgroup cgroup rw,cpu,cpuacct\n",
                   {"sys/fs/cgroup/cpu,cpuacct/cpu.cfs_quota_us": "50000\n",
                    "sys/fs/cgroup/cpu,cpuacct/cpu.cfs_period_us": "100000\n"})
    assert cpu_budget.cgroup_cpu_quota(cg, mi) == pytest.approx(0.5)


def test_no_quota(tmp_path):
    cg, mi = _fake(tmp_path, "4:cpu,cpuacct:/\n0::/\n",
                   "40 25 0:30 / ROOT/cpu rw - cgroup cgroup rw,cpu,cpuacct\n"
                   "30 25 0:26 / ROOT/unified rw - cgroup2 cgroup2 rw\n",
                   {"cpu/cpu.cfs_quota_us": "-1\n", "cpu/cpu.cfs_period_us": "100000\n", "unified/cpu.max": "max 100000\n"})
    assert cpu_budget.cgroup_cpu_quota(cg, mi) is None
    assert cpu_budget.cgroup_cpu_quota(tmp_path / "missing", tmp_path / "missing") is None


def test_available_cpus_rounds_the_quota_down_and_respects_affinity(monkeypatch):
    monkeypatch.setattr(cpu_budget, "affinity_cpus", lambda: 8)
    monkeypatch.setattr(cpu_budget, "cgroup_cpu_quota", lambda: 2.7)
    assert cpu_budget.available_cpus() == 2
    monkeypatch.setattr(cpu_budget, "cgroup_cpu_quota", lambda: 0.5)
    assert cpu_budget.available_cpus() == 1
    monkeypatch.setattr(cpu_budget, "cgroup_cpu_quota", lambda: None)
    assert cpu_budget.available_cpus() == 8
    assert cpu_budget.threads_per_worker(3, cpus=8) == 2 and cpu_budget.threads_per_worker(16, cpus=8) == 1


def test_affinity_of_a_pinned_process():
    """taskset -c 0: one CPU, whatever the machine has."""
    if not hasattr(os, "sched_setaffinity"):
        pytest.skip("no affinity on this platform")
    code = "import os; os.sched_setaffinity(0, {0}); from app.inference import cpu_budget; print(cpu_budget.affinity_cpus())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "1"


def test_thread_environment_keeps_an_operators_wait_policy(monkeypatch):
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    env = cpu_budget.thread_environment(3)
    assert env["OMP_NUM_THREADS"] == "3" and env["OPENBLAS_NUM_THREADS"] == "1"
    assert env["OMP_WAIT_POLICY"] == "PASSIVE" and env["OPENCV_THREAD_POOL_ACTIVE_WAIT_WORKER"] == "0"
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    assert cpu_budget.thread_environment(1)["OMP_WAIT_POLICY"] == "ACTIVE"


def test_limits_reach_torch_opencv_and_blas_in_a_fresh_process():
    code = ("from app.inference.cpu_budget import limit_threads; limit_threads(1); import torch, cv2; "
            "from threadpoolctl import threadpool_info; "
            "print(torch.get_num_threads(), cv2.getNumThreads(), "
            "max(i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'))")
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.split() == ["1", "1", "1"]
