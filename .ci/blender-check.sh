#!/usr/bin/env bash
# Verified imports in Blender (issue 16): Debian's blender in background mode runs the
# add-on (tools/blender) against the service on loopback with the shipped model, then
# imports the service's GLB and USD answers (tools/blender/check.py says what is checked).
# About a minute once blender is installed (apt: a few minutes the first time).
#
#   bash .ci/blender-check.sh        # env: HAIRNET_BLENDER_PORT (18100), STRANDS (2000)
#   HAIRNET_SCREENSHOT=1 bash .ci/blender-check.sh   # also renders docs/blender-hair.png
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
PORT=${HAIRNET_BLENDER_PORT:-18100}
STRANDS=${STRANDS:-2000}
OUT=${OUT:-$ROOT/build/blender-check}
log() { echo "[blender-check] $*" >&2; }

if ! command -v blender >/dev/null; then
    log "installing Debian's blender"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq blender >/dev/null
fi
make -s setup-dev   # skimage (the portrait) is a dev dependency; make test needs it next anyway
PY=$ROOT/.venv/bin/python
mkdir -p "$OUT"

# the shipped model on loopback; stopped on exit (only the process this script started)
HAIRNET_HOST=127.0.0.1 HAIRNET_PORT=$PORT "$PY" -m service >"$OUT/service.log" 2>&1 &
SERVICE=$!
trap 'kill $SERVICE 2>/dev/null || true' EXIT
for _ in $(seq 120); do
    curl -sf "http://127.0.0.1:$PORT/readyz" >/dev/null && break
    kill -0 $SERVICE 2>/dev/null || { cat "$OUT/service.log" >&2; exit 1; }
    sleep 1
done
curl -sf "http://127.0.0.1:$PORT/readyz" >/dev/null || { log "service not ready"; exit 1; }

# the portrait, and the service's own GLB and USD answers for the import checks
"$PY" -c "import cv2, skimage.data; cv2.imwrite('$OUT/portrait.jpg', skimage.data.astronaut()[..., ::-1])"
for fmt in glb usd; do
    curl -sf -F image=@"$OUT/portrait.jpg" -F strands=1000 -F format=$fmt \
        "http://127.0.0.1:$PORT/reconstruct" -o "$OUT/answer.$fmt"
done
SITE=$("$PY" -c "import os, pxr; print(os.path.dirname(os.path.dirname(pxr.__file__)))")
SHOT=()
[ -n "${HAIRNET_SCREENSHOT:-}" ] && SHOT=(--screenshot "$ROOT/docs/blender-hair.png")

blender -b --factory-startup --python-exit-code 1 --python tools/blender/check.py -- \
    --url "http://127.0.0.1:$PORT" --photo "$OUT/portrait.jpg" --strands "$STRANDS" \
    --glb "$OUT/answer.glb" --usd "$OUT/answer.usd" --usd-strands 1000 --site "$SITE" \
    "${SHOT[@]}" --out "$OUT" 2>&1 | grep -E '^\[blender-check\]|^Blender [0-9]|Error' || true
"$PY" - "$OUT/results.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
failed = [k for k, v in r["checks"].items() if not v["ok"]]
print(f"[blender-check] Blender {r['blender']}: {len(r['checks']) - len(failed)} passed, "
      f"{len(failed)} failed; not checked: {r['not_checked'] or 'none'}")
sys.exit(1 if failed or not r["checks"] else 0)
PY
