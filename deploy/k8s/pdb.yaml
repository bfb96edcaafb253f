apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: ionet
  namespace: ionet
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: ionet
      app.kubernetes.io/component: server
