# Prometheus configuration for the compose stack (deploy/docker-compose.yml).
# The service exposes prometheus-client metrics at /metrics on its HTTP port.
global:
  scrape_interval: 5s
  scrape_timeout: 4s
  evaluation_interval: 15s
  external_labels:
    stack: ionet

rule_files:
  - alerts.yml

scrape_configs:
  - job_name: ionet
    metrics_path: /metrics
    scheme: http
    static_configs:
      - targets:
          - ionet:8000
        labels:
          service: ionet

  - job_name: prometheus
    static_configs:
      - targets:
          - localhost:9090
