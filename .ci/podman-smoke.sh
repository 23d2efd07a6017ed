#!/usr/bin/env bash
# Container smoke test (issue 5): build the image with podman, start it with podman-compose
# from docker/compose.yaml, reconstruct one portrait through the published port, stop.
# Follows docs/SPEC.md §10 (the machine): podman + runc, a local debootstrap base image (no registry
# is reachable), the host's CA bundle mounted for pip. Needs root. About 5–10 minutes on
# a first run (base image, wheels), well under one when both are cached.
#
#   bash .ci/podman-smoke.sh            # env: HAIRNET_SMOKE_PORT (default 18000)
set -euo pipefail
cd "$(dirname "$0")/.."
PORT=${HAIRNET_SMOKE_PORT:-18000}
LOG_TAG=podman-smoke
# 1–4: podman, the base image, the model, the image (shared with .ci/scale-fault.sh)
source .ci/podman-build.sh

# 5. up, wait for readiness, one portrait through the published port, down
export HAIRNET_IMAGE=$IMAGE HAIRNET_PUBLISH_PORT=$PORT HAIRNET_BASE_IMAGE=$BASE \
       HAIRNET_MODEL_PATH=$MODEL
cleanup() { "$COMPOSE" -f docker/compose.yaml down -t 30 >/dev/null 2>&1 || true; }
trap cleanup EXIT
log "podman-compose up"
"$COMPOSE" -f docker/compose.yaml up -d hairnet >/dev/null
for _ in $(seq 1 120); do
    if curl -fsS "http://127.0.0.1:$PORT/readyz" >/dev/null 2>&1; then break; fi
    sleep 1
done
curl -fsS "http://127.0.0.1:$PORT/readyz"; echo
WORK=$(mktemp -d)
"$PY" - "$WORK" <<'PY'
import sys
from pathlib import Path

import cv2
import numpy as np

out = Path(sys.argv[1])
try:
    import skimage.data  # a real portrait
    cv2.imwrite(str(out / "portrait.jpg"), skimage.data.astronaut()[..., ::-1])
except ImportError:
    pass
from hairnet import orientation

label = np.zeros((256, 256), np.float32)
label[120:, 70:186] = 0.5
label[40:150, 50:206] = 1.0
image = orientation.encode(np.full((256, 256), 1.2, np.float32), label)
cv2.imwrite(str(out / "orientation.png"), orientation.to_bgr8(image))
PY
if [ -f "$WORK/portrait.jpg" ]; then
    curl -fsS -o "$WORK/hair.glb" -D "$WORK/headers" \
        -F image=@"$WORK/portrait.jpg" -F strands=1000 -F format=glb \
        "http://127.0.0.1:$PORT/reconstruct"
else
    curl -fsS -o "$WORK/hair.glb" -D "$WORK/headers" -F image=@"$WORK/orientation.png" \
        -F input=orientation -F strands=1000 -F format=glb \
        "http://127.0.0.1:$PORT/reconstruct"
fi
grep -i -E "^(x-strand-count|x-model-version|content-type)" "$WORK/headers"
"$PY" -c "import sys; from hairnet.formats import gltf; \
s = gltf.loads(open(sys.argv[1], 'rb').read()); assert s.shape == (1000, 100, 3), s.shape; \
print('[podman-smoke] OK:', s.shape[0], 'strands through the container')" "$WORK/hair.glb"
rm -rf "$WORK"
