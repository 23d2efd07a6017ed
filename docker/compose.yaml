# docker compose -f docker/compose.yaml up                 one replica on 127.0.0.1:8000
# docker compose -f docker/compose.yaml --profile scale up 3 replicas behind nginx on
#                                                          127.0.0.1:8080 (docs/SERVICE.md,
#                                                          "Scaling")
# (podman-compose reads the same file; .ci/podman-smoke.sh runs the first, .ci/scale-fault.sh
# the second.) In the `scale` profile `hairnet` is one of the replicas behind nginx, next to
# HAIRNET_EXTRA_REPLICAS (default 2) copies of it in `hairnet-replica`.
name: hairnet

x-service: &service
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      BASE: ${HAIRNET_BASE_IMAGE:-python:3.11-slim}
      MODEL: ${HAIRNET_MODEL_PATH:-models/hairnet-v1}
  image: ${HAIRNET_IMAGE:-localhost/hairnet:latest}
  environment:
    HAIRNET_PRECISION: ${HAIRNET_PRECISION:-fp32}
    HAIRNET_MAX_BATCH: ${HAIRNET_MAX_BATCH:-8}
    HAIRNET_MAX_WAIT_MS: ${HAIRNET_MAX_WAIT_MS:-5}
    HAIRNET_QUEUE_SIZE: ${HAIRNET_QUEUE_SIZE:-64}
    HAIRNET_REQUEST_TIMEOUT_S: ${HAIRNET_REQUEST_TIMEOUT_S:-30}
    HAIRNET_API_KEYS: ${HAIRNET_API_KEYS:-}
    HAIRNET_CORS_ORIGINS: ${HAIRNET_CORS_ORIGINS:-}
  healthcheck:
    test: ["CMD", "python3", "-c", "import sys, urllib.request as u; sys.exit(0 if u.urlopen('http://127.0.0.1:8000/readyz', timeout=2).status == 200 else 1)"]
    interval: 10s
    timeout: 3s
    retries: 3
    start_period: 60s
  stop_signal: SIGTERM
  stop_grace_period: 40s      # > HAIRNET_DRAIN_TIMEOUT_S: accepted requests finish
  restart: unless-stopped
  read_only: true
  tmpfs: [/tmp]
  security_opt: ["no-new-privileges:true"]

services:
  hairnet:
    <<: *service
    ports: ["127.0.0.1:${HAIRNET_PUBLISH_PORT:-8000}:8000"]

  hairnet-replica:
    <<: *service
    profiles: [scale]
    deploy:
      mode: replicated          # podman-compose reads `replicas` only with this
      replicas: ${HAIRNET_EXTRA_REPLICAS:-2}

  # nginx resolves both names once, at its start: every replica must exist by then (each
  # may still be loading: nginx skips a replica that refuses connections and retries it)
  lb:
    build:
      context: .
      dockerfile: nginx.Dockerfile
      args:
        BASE: ${HAIRNET_BASE_IMAGE:-python:3.11-slim}
    image: ${HAIRNET_LB_IMAGE:-localhost/hairnet-lb:latest}
    profiles: [scale]
    depends_on: [hairnet, hairnet-replica]
    ports: ["127.0.0.1:${HAIRNET_LB_PORT:-8080}:8080"]
    stop_signal: SIGQUIT        # graceful: requests in flight finish
    stop_grace_period: 40s
    restart: unless-stopped
    read_only: true
    tmpfs: [/tmp]
    security_opt: ["no-new-privileges:true"]
