"""The service's metric contract (ionet/api/prometheus.py) as the dashboard, the alerts and
the docs use it: each name and its Prometheus type. Histograms expose _bucket/_sum/_count."""

from __future__ import annotations

METRICS = {
    "ionet_pose_latency_seconds": "histogram",
    "ionet_queue_wait_seconds": "histogram",
    "ionet_inference_seconds": "histogram",
    "ionet_batch_size": "histogram",
    "ionet_sessions": "gauge",
    "ionet_samples_total": "counter",
    "ionet_samples_dropped_total": "counter",
    "ionet_windows_total": "counter",
    "ionet_poses_total": "counter",
    "ionet_poses_dropped_total": "counter",
    "ionet_errors_total": "counter",
    "ionet_attachment_switches_total": "counter",
    "ionet_capacity_sessions": "gauge",
    "ionet_loop_occupancy": "gauge",
    "ionet_stream_throttled_seconds_total": "counter",
    "ionet_windows_abandoned_total": "counter",
    "ionet_checkpoints_total": "counter",
    "ionet_state_store_up": "gauge",
    "ionet_http_requests_total": "counter",
    "ionet_http_request_duration_seconds": "histogram",
    "ionet_build_info": "gauge",
    "ionet_model_info": "gauge",
}
HISTOGRAMS = {name for name, kind in METRICS.items() if kind == "histogram"}
METRIC_NAMES = set(METRICS)
