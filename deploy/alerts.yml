# Alerting rules for ionet; loaded by deploy/prometheus.yml (check: promtool check rules).
groups:
  - name: ionet
    rules:
      - alert: IonetDown
        expr: up{job="ionet"} == 0
        for: 1m
        labels:
          severity: critical
        annotations:
          summary: "ionet target {{ $labels.instance }} is not being scraped"

      - alert: IonetPoseLatencyHigh
        expr: >-
          histogram_quantile(0.99, sum by (le) (rate(ionet_pose_latency_seconds_bucket[5m])))
          > 0.05
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "pose latency p99 is {{ $value | humanizeDuration }} (budget 50 ms)"
          description: >-
            Stride-complete to pose-sent latency is over budget. Check batch size and
            inference p95 on the dashboard; the instance may need more CPU or replicas.

      - alert: IonetPosesDropped
        expr: sum(rate(ionet_poses_dropped_total[5m])) > 0
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "ionet is dropping poses ({{ $value | humanize }}/s)"
          description: "Poses are computed but cannot be delivered: slow or stuck clients."

      - alert: IonetErrorRateHigh
        expr: sum(rate(ionet_errors_total[5m])) > 1
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "ionet errors at {{ $value | humanize }}/s"
          description: "See the 'Errors by code' panel for which code."
