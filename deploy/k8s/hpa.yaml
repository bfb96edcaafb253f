# Scale on CPU: inference is CPU-bound, and pose latency degrades sharply near saturation
# (see docs/benchmarks.md), so the target leaves headroom. Streams stay on the pod they opened
# on, so scaling out helps new sessions only; scale-down is slow to avoid churning streams.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: ionet
  namespace: ionet
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: ionet
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 60
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 30
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
    scaleDown:
      stabilizationWindowSeconds: 600
      policies:
        - type: Pods
          value: 1
          periodSeconds: 300
