# The HairNet service: N replicas of docker/Dockerfile's image (model inside, non-root,
# read-only root). Numbers follow docs/SERVICE.md, "Scaling":
#   CPU request = HAIRNET_WORKERS (2): one model worker a core; set the workers explicitly,
#     since the default (the cores the process may run on) sees the node's cores here
#   memory (RSS, measured): 0.53 GB ready, 0.57 GB under 1K-strand load; each 30K-strand
#     request in flight adds ~0.25 GB (1.5 GB with 4, 2.7 GB with 8 at once). Workers ×
#     max batch (2 × 4) bounds the requests in the model, so the 3 GiB limit holds them
#   grace = preStop (10 s) + HAIRNET_DRAIN_TIMEOUT_S (30 s) + 5 s: on SIGTERM the replica
#     answers what it has accepted (new requests: 503 + Retry-After) before it exits
apiVersion: apps/v1
kind: Deployment
metadata:
  name: hairnet
  labels:
    app.kubernetes.io/name: hairnet
    app.kubernetes.io/component: api
spec:
  # no `replicas`: the HorizontalPodAutoscaler (hpa.yaml, at least 3) owns the count, and
  # re-applying this file does not reset it
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: hairnet
      app.kubernetes.io/component: api
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0   # a new replica is ready (model loaded, warmed) before one goes
  template:
    metadata:
      labels:
        app.kubernetes.io/name: hairnet
        app.kubernetes.io/component: api
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8000"
        prometheus.io/path: /metrics
    spec:
      automountServiceAccountToken: false
      enableServiceLinks: false
      terminationGracePeriodSeconds: 45
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: hairnet
              app.kubernetes.io/component: api
      containers:
        - name: hairnet
          image: hairnet
          imagePullPolicy: IfNotPresent
          ports:
            - name: http
              containerPort: 8000
              protocol: TCP
          env:
            - name: HAIRNET_HOST
              value: "0.0.0.0"
            - name: HAIRNET_PORT
              value: "8000"
            - name: HAIRNET_WORKERS          # = resources.requests.cpu
              value: "2"
            - name: HAIRNET_MAX_BATCH        # 4, not 8: bounds memory at 30K strands
              value: "4"
            - name: HAIRNET_QUEUE_SIZE       # ≈ deadline / 2 × throughput; beyond: 503
              value: "64"
            - name: HAIRNET_REQUEST_TIMEOUT_S
              value: "30"
            - name: HAIRNET_DRAIN_TIMEOUT_S
              value: "30"
            - name: HAIRNET_API_KEYS         # comma-separated; README.md: create the Secret
              valueFrom:
                secretKeyRef:
                  name: hairnet-api-keys
                  key: api-keys
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              memory: 3Gi   # no CPU limit: throttling a replica in the middle of a batch
                            # only adds latency; the request reserves its cores
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp                       # the numba cache is copied here at start
              mountPath: /tmp
          startupProbe:                       # model load + warm-up, up to 2 minutes
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:                     # 503 while loading or draining
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          livenessProbe:                      # lenient: a busy replica answers slowly
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          lifecycle:
            preStop:
              # keep serving while the endpoint removal reaches every node's proxy (and
              # ingress); then the kubelet sends SIGTERM and the drain starts
              exec:
                command: ["sleep", "10"]
      volumes:
        - name: tmp
          emptyDir:
            medium: Memory
            sizeLimit: 256Mi
