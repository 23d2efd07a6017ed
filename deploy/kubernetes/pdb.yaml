# Voluntary disruptions (node drains, cluster upgrades) take one replica at a time; each
# one drains as on any SIGTERM (Deployment: preStop, terminationGracePeriodSeconds).
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: hairnet
  labels:
    app.kubernetes.io/name: hairnet
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: hairnet
      app.kubernetes.io/component: api
