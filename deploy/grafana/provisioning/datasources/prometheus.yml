# Grafana datasource provisioning: the dashboard refers to this datasource by its fixed uid.
apiVersion: 1

datasources:
  - name: Prometheus
    uid: ionet-prometheus
    type: prometheus
    access: proxy
    url: http://prometheus:9090
    isDefault: true
    editable: false
    jsonData:
      timeInterval: 5s
      httpMethod: POST
