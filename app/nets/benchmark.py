"""CPU timings and sizes of the networks: ``python -m app bench-nets``.

* lite profiles (``lite`` and its named variants such as ``lite-lite0``): forward latency at 1x3x192x640 (the predictor's working resolution) with 2 threads
  under ``torch.inference_mode()``, and training throughput (samples/s of forward + loss + backward +
  Adam step) at batch 4 x 3 x 128 x 384 with 1 thread;
* paper profiles: one forward at 1x3x256x512 (2 threads), to show the gap;
* parameter counts of both.

Timings are medians (and minima) of ``runs`` repetitions after one warm-up, because the CPUs are shared
and noisy; the load average is printed with them. With 2 threads on a busy machine the median can be
many times the minimum (a thread waits at every barrier for its descheduled partner), so compare wall
times only at a similar load. The "cpu" columns time single-threaded runs with ``time.thread_time``
(CPU seconds of the calling thread, which does all the work at 1 thread): they ignore time spent
descheduled, so they stay comparable on a loaded machine, though shared caches still inflate them
somewhat. Inputs are synthetic (:mod:`app.nets.examples`): speed does not depend on the values.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import torch
from torch import Tensor, nn

from app.nets.examples import example_inputs
from app.nets.outputs import MTOutput
from app.nets.registry import NETWORKS, build_network
from app.training.losses import multitask_loss, output_loss

LITE_FORWARD_HW = (192, 640)
TRAIN_HW = (128, 384)
TRAIN_BATCH = 4
PAPER_FORWARD_HW = (256, 512)


@contextmanager
def num_threads(n: int) -> Iterator[None]:
    """Run a block with ``n`` intra-op threads, restoring the previous setting."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


Clock = Callable[[], float]


def seconds(fn: Callable[[], object], runs: int, warmup: int = 1, clock: Clock = time.perf_counter
            ) -> list[float]:
    """Seconds (of ``clock``: wall by default) of ``runs`` calls of ``fn`` after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        start = clock()
        fn()
        times.append(clock() - start)
    return times


def param_count(net: nn.Module) -> int:
    return sum(p.numel() for p in net.parameters())


def forward_seconds(net: nn.Module, hw: tuple[int, int], runs: int, threads: int = 2,
                    warmup: int = 1, clock: Clock = time.perf_counter) -> list[float]:
    """Seconds of eval-mode forwards at batch 1 under ``torch.inference_mode()``."""
    net.eval()
    inputs = example_inputs(net, batch=1, hw=hw)
    with num_threads(threads), torch.inference_mode():
        return seconds(lambda: net(**inputs), runs, warmup, clock)


def _loss(net: nn.Module, out: object, gt: Tensor) -> Tensor:
    maxdisp = net.cfg.maxdisp  # type: ignore[union-attr]
    if isinstance(out, MTOutput):
        return multitask_loss(out, gt, maxdisp=maxdisp)
    return output_loss(out, gt, maxdisp=maxdisp)  # type: ignore[arg-type]


def train_step_seconds(net: nn.Module, runs: int, batch: int = TRAIN_BATCH, hw: tuple[int, int] = TRAIN_HW,
                       threads: int = 1, clock: Clock = time.perf_counter) -> list[float]:
    """Seconds of full training steps (forward, loss, backward, Adam step) at ``batch`` x 3 x ``hw``."""
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    inputs = example_inputs(net, batch=batch, hw=hw)
    maxdisp = net.cfg.maxdisp  # type: ignore[union-attr]
    gt = torch.rand(batch, *hw, generator=torch.Generator().manual_seed(1)) * (maxdisp - 1) + 0.5

    def step() -> None:
        opt.zero_grad(set_to_none=True)
        _loss(net, net(**inputs), gt).backward()
        opt.step()

    with num_threads(threads):
        return seconds(step, runs, clock=clock)


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} CPUs"


def main(runs: int = 5) -> None:
    """Print the lite and paper numbers described in the module docstring."""
    h, w = LITE_FORWARD_HW
    th, tw = TRAIN_HW
    med = statistics.median
    print(f"lite, {_load()}\n  forward 1x3x{h}x{w} under inference_mode: wall s with 2 threads "
          f"(median, min of {runs}), cpu s with 1 thread (median)\n  train step {TRAIN_BATCH}x3x{th}x{tw}, "
          "forward + loss + backward + Adam, 1 thread: samples/s by wall (median, best) and by cpu (median)")
    print(f"{'network':<30}{'params':>10}{'fwd wall':>10}{'min':>7}{'fwd cpu':>9}"
          f"{'train/s wall':>14}{'best':>7}{'train/s cpu':>13}")
    # every CPU variant: "lite" and its named alternatives (e.g. "lite-lite0", the pretrained encoder)
    for name, profile in [(n, p) for n, cls in NETWORKS.items() for p in cls.PROFILES if p.startswith("lite")]:
        torch.manual_seed(0)
        net = build_network(name, profile)
        fwd = forward_seconds(net, LITE_FORWARD_HW, runs)
        fwd_cpu = forward_seconds(net, LITE_FORWARD_HW, runs, threads=1, clock=time.thread_time)
        step = train_step_seconds(net, runs)
        step_cpu = train_step_seconds(net, runs, clock=time.thread_time)
        label = name if profile == "lite" else f"{name} ({profile})"
        print(f"{label:<30}{param_count(net):>10,}{med(fwd):>10.3f}{min(fwd):>7.3f}{med(fwd_cpu):>9.3f}"
              f"{TRAIN_BATCH / med(step):>14.2f}{TRAIN_BATCH / min(step):>7.2f}"
              f"{TRAIN_BATCH / med(step_cpu):>13.2f}", flush=True)
    h, w = PAPER_FORWARD_HW
    print(f"paper: one forward 1x3x{h}x{w} under inference_mode, 2 threads; {_load()}")
    print(f"{'network':<18}{'params':>10}{'fwd wall':>10}")
    for name in NETWORKS:
        torch.manual_seed(0)
        net = build_network(name, "paper")
        fwd = forward_seconds(net, PAPER_FORWARD_HW, runs=1, warmup=0)
        print(f"{name:<18}{param_count(net):>10,}{fwd[0]:>10.3f}", flush=True)
    print(f"done; {_load()}")
