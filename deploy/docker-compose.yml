# ionet with Prometheus and Grafana.  From the repository root:
#   docker compose -f deploy/docker-compose.yml up --build -d
# ionet:      http://127.0.0.1:8000   (WebSocket /v1/stream, REST /v1/trajectory, /metrics)
# Prometheus: http://127.0.0.1:9090   Grafana: http://127.0.0.1:3000 (dashboard "ionet")
# LOOPBACK ONLY: every port below is published on 127.0.0.1, so nothing but this machine can
# reach ionet (no phone on the network) while it runs without IONET_AUTH_SECRET. To serve
# phones, add a token secret and TLS first: docs/operations.md, "Serving beyond this machine".
# Compose v2 (`docker compose`); also the legacy `docker-compose` 1.29 (no top-level `name:`,
# which it rejects: the project is named after this folder, or `-p ionet`).

services:
  ionet:
    build:
      context: ..
      dockerfile: Dockerfile
    image: ionet:0.1.0
    restart: unless-stopped
    environment:
      IONET_HOST: 0.0.0.0
      IONET_PORT: "8000"
    ports:
      - "127.0.0.1:8000:8000" # this machine only (see the top of this file)
    cpus: 2.0
    mem_limit: 2g
    stop_grace_period: 20s
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2)"
      interval: 10s
      timeout: 3s
      start_period: 30s
      retries: 3

  prometheus:
    image: prom/prometheus:v2.53.2
    restart: unless-stopped
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.path=/prometheus
      - --storage.tsdb.retention.time=15d
      - --web.listen-address=0.0.0.0:9090
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - ./alerts.yml:/etc/prometheus/alerts.yml:ro
      - prometheus-data:/prometheus
    ports:
      - "127.0.0.1:9090:9090"
    depends_on:
      ionet:
        condition: service_healthy

  grafana:
    image: grafana/grafana-oss:11.2.0
    restart: unless-stopped
    environment:
      GF_SECURITY_ADMIN_USER: admin
      GF_SECURITY_ADMIN_PASSWORD: ${GRAFANA_ADMIN_PASSWORD:-admin}
      GF_USERS_ALLOW_SIGN_UP: "false"
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /etc/grafana/dashboards/ionet.json
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/etc/grafana/dashboards:ro
      - grafana-data:/var/lib/grafana
    ports:
      - "127.0.0.1:3000:3000"
    depends_on:
      - prometheus

volumes:
  prometheus-data:
  grafana-data:
