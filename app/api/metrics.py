"""Prometheus metrics of one app instance (its own registry: no global state, several apps in one
process do not collide). Request counts and latency per endpoint and mode come from the request
middleware; queue depth, busy workers and the pool's counters are read from the pool at scrape time."""

from __future__ import annotations

from typing import Callable

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily

from app.inference.worker_pool import PoolStatus

LATENCY_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0)


class _PoolCollector:
    def __init__(self, status: Callable[[], PoolStatus | None]) -> None:
        self._status = status

    def describe(self):
        return []

    def collect(self):
        st = self._status()
        if st is None:
            return
        yield GaugeMetricFamily("tw_queue_depth", "Jobs waiting for a free worker", value=st.queue_depth)
        yield GaugeMetricFamily("tw_queue_capacity", "Jobs that may wait before new ones are refused",
                                value=st.queue_size)
        yield GaugeMetricFamily("tw_workers_busy", "Workers running a job", value=st.busy)
        yield GaugeMetricFamily("tw_workers_ready", "Workers that have loaded and warmed their models",
                                value=sum(1 for w in st.workers if w.state in ("ready", "busy")))
        yield GaugeMetricFamily("tw_workers", "Configured worker processes", value=len(st.workers))
        jobs = CounterMetricFamily("tw_jobs", "Jobs by outcome: completed, failed (domain or internal error), "
                                   "crashed (the worker running it died), retried (run again after a crash), "
                                   "poisoned (killed a second worker; answered 500), expired (skipped by a "
                                   "worker after the deadline), dropped (removed from the queue after a "
                                   "timeout)", labels=["outcome"])
        for k in ("completed", "failed", "crashed", "retried", "poisoned", "expired", "dropped"):
            jobs.add_metric([k], st.counters.get(k, 0))
        yield jobs
        yield CounterMetricFamily("tw_rejections", "Jobs refused at once because the queue was full",
                                  value=st.counters.get("rejected", 0))
        yield CounterMetricFamily("tw_worker_restarts", "Workers replaced after they died",
                                  value=st.counters.get("restarts", 0))


class ServiceMetrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=False)
        self.requests = Counter("tw_requests", "HTTP requests", ["endpoint", "mode", "status"],
                                registry=self.registry)
        self.latency = Histogram("tw_request_duration_seconds", "HTTP request latency", ["endpoint", "mode"],
                                 buckets=LATENCY_BUCKETS, registry=self.registry)
        #: API requests received and not answered yet (health and metrics scrapes not counted): what a stop
        #: waits for on Ray, where the jobs are the replicas' and the answers still pass this process.
        self.requests_in_flight = 0
        Gauge("tw_requests_in_flight", "API requests received and not answered yet",
              registry=self.registry).set_function(lambda: self.requests_in_flight)
        self._status: Callable[[], PoolStatus | None] = lambda: None
        self.registry.register(_PoolCollector(lambda: self._status()))

    def bind_pool(self, status: Callable[[], PoolStatus | None]) -> None:
        self._status = status

    def observe(self, endpoint: str, mode: str, status: int, seconds: float) -> None:
        self.requests.labels(endpoint, mode, str(status)).inc()
        self.latency.labels(endpoint, mode).observe(seconds)

    def render(self) -> bytes:
        return generate_latest(self.registry)
