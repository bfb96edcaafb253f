# Grafana dashboard provisioning: loads every JSON dashboard under the mounted folder.
apiVersion: 1

providers:
  - name: ionet
    orgId: 1
    folder: ionet
    type: file
    disableDeletion: true
    allowUiUpdates: false
    updateIntervalSeconds: 30
    options:
      path: /etc/grafana/dashboards
      foldersFromFilesStructure: false
