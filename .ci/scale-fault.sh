#!/usr/bin/env bash
# Fault test of the scaled stack (issue 17): the compose `scale` profile (3 replicas behind
# nginx, both images built here from the local Debian base) on 127.0.0.1, a bounded load
# of 1K-strand requests from 8 clients, one replica killed with SIGKILL and another stopped
# with SIGTERM mid-run (.ci/scale_fault.py says what is checked). Prints the counts and
# p50/p99 before, during and after the faults; exits non-zero when a request is lost,
# hangs or gets a status other than 200 / 503 with Retry-After. Needs root. A few minutes
# when the images are cached (.ci/podman-smoke.sh builds the service's first).
#
#   bash .ci/scale-fault.sh            # env: HAIRNET_LB_PORT (default 18080)
#   python .ci/scale_fault.py --host   # the same test without containers (Debian's nginx)
set -euo pipefail
cd "$(dirname "$0")/.."
LOG_TAG=scale-fault
# podman, the base image, the model, the service image (shared with .ci/podman-smoke.sh)
source .ci/podman-build.sh

LB_IMAGE=localhost/hairnet-lb:smoke
log "building $LB_IMAGE"
podman build -q --format docker -f docker/nginx.Dockerfile -t "$LB_IMAGE" \
    --build-arg BASE="$BASE" docker/ >/dev/null

export HAIRNET_IMAGE=$IMAGE HAIRNET_LB_IMAGE=$LB_IMAGE HAIRNET_BASE_IMAGE=$BASE \
       HAIRNET_MODEL_PATH=$MODEL HAIRNET_LB_PORT=${HAIRNET_LB_PORT:-18080} \
       HAIRNET_PUBLISH_PORT=${HAIRNET_SCALE_DIRECT_PORT:-18001}
STACK=("$COMPOSE" -f docker/compose.yaml --profile scale)
cleanup() { "${STACK[@]}" down -t 40 >/dev/null 2>&1 || true; }
trap cleanup EXIT
cleanup   # a stack left over from an interrupted run
log "podman-compose --profile scale up"
"${STACK[@]}" up -d >/dev/null
names=$(podman ps -a --filter label=io.podman.compose.project=hairnet --format '{{.Names}}')
REPLICAS=$(grep -v '_lb_' <<<"$names" | sort | paste -sd, -)
LB=$(grep '_lb_' <<<"$names" | head -1)
log "replicas: $REPLICAS; load balancer: $LB"
rc=0
"$PY" .ci/scale_fault.py --compose --lb-url "http://127.0.0.1:$HAIRNET_LB_PORT" \
    --lb-container "$LB" --replicas "$REPLICAS" || rc=$?
# the load balancer following the replicas' addresses (nginx-entrypoint.sh)
podman logs "$LB" 2>&1 >/dev/null | grep -E '^replicas' | sed 's/^/[scale-fault] lb: /' || true
exit "$rc"
