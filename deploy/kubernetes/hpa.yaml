# Scale on CPU: every request is CPU work on the replica that takes it (network, preprocess,
# model; docs/BENCHMARKS.md), so CPU use tracks load. The better signal is the queue:
# hairnet_queue_depth (GET /metrics) grows before latency does and says when a replica
# is behind whatever the CPU reads; hpa-queue-depth.yaml scales on it where a custom
# metrics adapter (prometheus-adapter) publishes it.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: hairnet
  labels:
    app.kubernetes.io/name: hairnet
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: hairnet
  minReplicas: 3
  maxReplicas: 12
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70   # of the CPU request (= HAIRNET_WORKERS cores)
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 0
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
    scaleDown:
      stabilizationWindowSeconds: 300   # a replica takes ~20-60 s to load and warm up
      policies:
        - type: Pods
          value: 1
          periodSeconds: 60
