"""The benchmark's measuring functions run on every network and restore the thread setting."""

from __future__ import annotations

import pytest
import torch

from app.nets import NETWORKS, build_network
from app.nets.benchmark import forward_seconds, num_threads, param_count, train_step_seconds


@pytest.mark.parametrize("name", list(NETWORKS))
def test_measurements_run_on_tiny_nets(name):
    net = build_network(name, "tiny")
    fwd = forward_seconds(net, (64, 128), runs=2, threads=1, warmup=0)
    step = train_step_seconds(net, runs=1, batch=2, hw=(64, 128))
    assert len(fwd) == 2 and all(t > 0 for t in fwd) and len(step) == 1 and step[0] > 0
    assert param_count(net) == sum(p.numel() for p in net.parameters()) > 0


def test_num_threads_restores():
    before = torch.get_num_threads()
    with num_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
