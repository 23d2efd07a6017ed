# Sourced by .ci/podman-smoke.sh and .ci/scale-fault.sh (bash, set -euo pipefail, in the
# repository root): podman, runc, debootstrap, podman-compose and the two settings this
# kernel needs; the local Debian base image; the model; the service image. Follows
# docs/SPEC.md §10: no registry is reachable, pip goes through the host's CA bundle.
# Sets BASE, IMAGE, CA, PY, COMPOSE, MODEL and log(). Cached steps take seconds.
ROOT=$(pwd)
BASE=localhost/debian-py:bookworm
IMAGE=${IMAGE:-localhost/hairnet:smoke}
CA=/etc/ssl/certs/ca-certificates.crt
PY=${PYTHON:-$ROOT/.venv/bin/python}
[ -x "$PY" ] || PY=python3
log() { echo "[${LOG_TAG:-podman}] $*" >&2; }

# 1. podman, runc, debootstrap and the two settings this kernel needs
if ! command -v podman >/dev/null || ! command -v runc >/dev/null \
        || ! command -v debootstrap >/dev/null; then
    log "installing podman, runc, debootstrap"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq podman runc debootstrap >/dev/null
fi
if ! grep -qs 'runtime = "runc"' /etc/containers/containers.conf; then
    mkdir -p /etc/containers
    printf '[containers]\ndefault_ulimits = []\n\n[engine]\nruntime = "runc"\n' \
        > /etc/containers/containers.conf
fi
if ! command -v podman-compose >/dev/null && [ ! -x "$(dirname "$PY")/podman-compose" ]; then
    log "installing podman-compose"
    "$PY" -m pip install -q podman-compose
fi
COMPOSE=$(command -v podman-compose || echo "$(dirname "$PY")/podman-compose")

# 2. a local base image: Debian bookworm with python3 and venv (about 40 s)
if ! podman image exists "$BASE"; then
    MIRROR=$(awk '/^URIs:/ {print $2; exit}' /etc/apt/sources.list.d/debian.sources \
             2>/dev/null || true)
    MIRROR=${MIRROR:-http://deb.debian.org/debian}
    ROOTFS=$(mktemp -d)
    log "debootstrap $MIRROR → $BASE"
    debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates bookworm \
        "$ROOTFS" "$MIRROR" >/dev/null
    tar -C "$ROOTFS" -c . | podman import - "$BASE" >/dev/null
    rm -rf "$ROOTFS"
fi

# 3. the model: the shipped one, else the dev model (built here, baked in the same way)
MODEL=models/hairnet-v1
if [ ! -f "$MODEL/model.json" ]; then
    MODEL=build/podman-model
    log "no models/hairnet-v1 yet: baking the dev model ($MODEL)"
    "$PY" -m service.inference.devmodel "$MODEL" >/dev/null
fi

# 4. build (compose cannot mount the CA bundle into a build, so podman builds it)
log "building $IMAGE"
podman build -q -f docker/Dockerfile -t "$IMAGE" \
    -v "$CA:$CA:ro" --build-arg PIP_CERT="$CA" \
    --build-arg BASE="$BASE" --build-arg MODEL="$MODEL" . >/dev/null
