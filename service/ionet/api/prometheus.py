"""Prometheus metrics of one service instance, in a registry of their own.

The names are a contract with the Grafana dashboard: change them only together. No metric is
labelled by device: the number of devices is unbounded, label values must not be.
"""

from __future__ import annotations

from collections.abc import Iterable

from prometheus_client import (
    GC_COLLECTOR,
    PLATFORM_COLLECTOR,
    PROCESS_COLLECTOR,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    Info,
    disable_created_metrics,
    generate_latest,
)

from ionet import __version__

# `*_created` series double the output and no dashboard or alert reads them.
disable_created_metrics()

# Fine between 1 and 100 ms, where batching deadlines and inference times live.
TIME_BUCKETS = (
    0.0005,
    0.001,
    0.002,
    0.003,
    0.005,
    0.0075,
    0.01,
    0.015,
    0.02,
    0.03,
    0.05,
    0.075,
    0.1,
    0.15,
    0.25,
    0.5,
    1.0,
)
BATCH_BUCKETS = (1, 2, 4, 8, 16, 32, 64, 128)
# HTTP answers: a probe takes about a millisecond, an hour's trajectory tens of seconds.
HTTP_BUCKETS = (
    0.001,
    0.0025,
    0.005,
    0.01,
    0.025,
    0.05,
    0.1,
    0.25,
    0.5,
    1.0,
    2.5,
    5.0,
    10.0,
    30.0,
    60.0,
)


class Metrics:
    """The service's metrics; a fresh registry per instance keeps test servers independent."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        # What an operator expects of any process: process_* (CPU, memory, open files),
        # python_info and python_gc_* (prometheus-client's own collectors).
        for collector in (PROCESS_COLLECTOR, PLATFORM_COLLECTOR, GC_COLLECTOR):
            r.register(collector)
        self.pose_latency = Histogram(
            "ionet_pose_latency_seconds",
            "Stride complete (samples received) to pose sent",
            buckets=TIME_BUCKETS,
            registry=r,
        )
        self.queue_wait = Histogram(
            "ionet_queue_wait_seconds",
            "Window queued to its batch starting inference",
            ["model"],
            buckets=TIME_BUCKETS,
            registry=r,
        )
        self.inference = Histogram(
            "ionet_inference_seconds",
            "Model run time per micro-batch",
            ["model"],
            buckets=TIME_BUCKETS,
            registry=r,
        )
        self.batch_size = Histogram(
            "ionet_batch_size",
            "Windows per micro-batch",
            ["model"],
            buckets=BATCH_BUCKETS,
            registry=r,
        )
        self.sessions = Gauge("ionet_sessions", "Open streaming sessions", registry=r)
        self.capacity = Gauge(
            "ionet_capacity_sessions", "Streams admitted at once (IONET_MAX_SESSIONS)", registry=r
        )
        self.loop_occupancy = Gauge(
            "ionet_loop_occupancy",
            "Share of wall time the event loop's thread ran or waited for a CPU (smoothed)",
            registry=r,
        )
        self.throttled = Counter(
            "ionet_stream_throttled_seconds_total",
            "Time streams sending faster than IONET_STREAM_RATE were not read",
            registry=r,
        )
        self.windows_abandoned = Counter(
            "ionet_windows_abandoned_total",
            "Queued windows skipped because their session had closed",
            ["model"],
            registry=r,
        )
        self.samples = Counter("ionet_samples_total", "IMU samples received", registry=r)
        self.samples_dropped = Counter(
            "ionet_samples_dropped_total",
            "IMU samples received but not used",
            ["reason"],
            registry=r,
        )
        self.windows = Counter("ionet_windows_total", "Windows inferred", ["model"], registry=r)
        self.poses = Counter("ionet_poses_total", "Poses computed (stream and REST)", registry=r)
        self.poses_dropped = Counter(
            "ionet_poses_dropped_total", "Poses dropped from a full send queue", registry=r
        )
        self.errors = Counter("ionet_errors_total", "Errors reported", ["code"], registry=r)
        self.checkpoints = Counter(
            "ionet_checkpoints_total",
            "State-store writes: checkpoints saved, refused (another owner) or failed",
            ["result"],
            registry=r,
        )
        self.state_store_up = Gauge(
            "ionet_state_store_up", "Whether the last state-store write landed", registry=r
        )
        self.state_store_up.set(1)
        for result in ("saved", "refused", "failed"):
            self.checkpoints.labels(result=result)
        self.attachment_switches = Counter(
            "ionet_attachment_switches_total",
            "Attachment changes within a session or request",
            registry=r,
        )
        # Label values: route templates and a few methods only (api/http_metrics.py).
        self.http_requests = Counter(
            "ionet_http_requests_total",
            "HTTP requests answered, by route template, method and status",
            ["route", "method", "status"],
            registry=r,
        )
        self.http_duration = Histogram(
            "ionet_http_request_duration_seconds",
            "HTTP request received to its answer sent, by route template and method",
            ["route", "method"],
            buckets=HTTP_BUCKETS,
            registry=r,
        )
        # Which build answers, and which model files it loaded: what a dashboard shows beside
        # a change in the figures.
        Info("ionet_build", "The ionet package version", registry=r).info({"version": __version__})
        self.model_info = Info(
            "ionet_model",
            "Model files loaded (sha256 as the manifest states and load verified)",
            ["model"],
            registry=r,
        )

    def declare(self, models: Iterable[str], reasons: Iterable[str], codes: Iterable[str]) -> None:
        """Create every known label child so dashboards see zeros, not absent series."""
        for model in models:
            families = (
                self.queue_wait,
                self.inference,
                self.batch_size,
                self.windows,
                self.windows_abandoned,
            )
            for family in families:
                family.labels(model=model)
        for reason in reasons:
            self.samples_dropped.labels(reason=reason)
        for code in codes:
            self.errors.labels(code=code)

    def loaded(self, files: Iterable[tuple[str, str, str]]) -> None:
        """One `ionet_model_info` series for each (model, precision, sha256) loaded."""
        for model, precision, sha256 in files:
            self.model_info.labels(model=model).info({"precision": precision, "sha256": sha256})

    def render(self) -> bytes:
        return generate_latest(self.registry)
