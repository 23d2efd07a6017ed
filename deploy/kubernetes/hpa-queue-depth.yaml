# Alternative to hpa.yaml (use one or the other: both are named `hairnet`), for clusters
# where prometheus-adapter (or another custom metrics API) publishes the replicas'
# hairnet_queue_depth gauge as a per-pod metric. Jobs waiting for the model are the
# direct measure of a replica falling behind: at 2 workers and ~50 ms a 1K-strand job,
# 4 waiting is ~0.1 s of queue; CPU stays as a second signal. Not in kustomization.yaml:
#   kubectl apply -k deploy/kubernetes && kubectl apply -f deploy/kubernetes/hpa-queue-depth.yaml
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
    - type: Pods
      pods:
        metric:
          name: hairnet_queue_depth
        target:
          type: AverageValue
          averageValue: "4"
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 80
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
