#!/usr/bin/env bash
# Verified imports in Blender (issue 16): Debian's blender in background mode runs the
# add-on (tools/blender) against the service on loopback with the shipped model, then
# imports the service's GLB and USD answers (tools/blender/check.py says what is checked).
# Alembic: Debian's blender is built without it, so the same check runs a second time in
# PyPI's bpy (Blender as a Python module, built with Alembic and USD) in its own venv, and
# both runs get PyPI's alembic3d (PyAlembic) for the add-on's groom writer and the
# read-back. About two minutes once installed (apt, and about 400 MB from PyPI, the first
# time). Exit 0: all passed; 1: a check failed; 77: nothing failed but Alembic could not
# be checked (the wheels could not be installed), said loudly: never a silent pass.
#
#   bash .ci/blender-check.sh        # env: HAIRNET_BLENDER_PORT (18100), STRANDS (2000),
#                                    # BPY_VERSION (5.0.1), BPY_VENV (build/bpy-venv),
#                                    # HAIRNET_PYTHON (an existing dev venv's python)
#   HAIRNET_SCREENSHOT=1 bash .ci/blender-check.sh   # also renders docs/blender-hair.png
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
PORT=${HAIRNET_BLENDER_PORT:-18100}
STRANDS=${STRANDS:-2000}
OUT=${OUT:-$ROOT/build/blender-check}
BPY_VERSION=${BPY_VERSION:-5.0.1}
ALEMBIC3D=alembic3d==1.8.12.1
BPY_VENV=${BPY_VENV:-$ROOT/build/bpy-venv}
ABC_SITE=${ABC_SITE:-$ROOT/build/abc-site}
log() { echo "[blender-check] $*" >&2; }
loud() { log "$(printf '!%.0s' $(seq 78))"; log "$*"; log "$(printf '!%.0s' $(seq 78))"; }

if ! command -v blender >/dev/null; then
    log "installing Debian's blender"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq blender >/dev/null
fi
if [ -n "${HAIRNET_PYTHON:-}" ]; then
    PY=$HAIRNET_PYTHON
else
    make -s setup-dev   # skimage (the portrait) is a dev dependency; make test needs it next
    PY=$ROOT/.venv/bin/python
fi
mkdir -p "$OUT"

# Alembic: bpy + alembic3d in their own venv (never the project's), and alembic3d alone in
# a folder for Debian's blender, built for that blender's Python
ALEMBIC=ok
BLENDER_PY=$(blender -b --factory-startup --python-expr \
    "import sys; print('PYVER %d.%d' % sys.version_info[:2])" 2>/dev/null | sed -n 's/^PYVER //p')
if ! "$BPY_VENV/bin/python" -c "import importlib.metadata as m, alembic3d; \
        assert m.version('bpy') == '$BPY_VERSION'" 2>/dev/null; then
    log "installing bpy==$BPY_VERSION and $ALEMBIC3D into $BPY_VENV (about 390 MB from PyPI)"
    t0=$(date +%s)
    rm -rf "$BPY_VENV"
    if "$PY" -m venv "$BPY_VENV" && "$BPY_VENV/bin/python" -m pip install -q --disable-pip-version-check \
            "bpy==$BPY_VERSION" "$ALEMBIC3D" >"$OUT/bpy-pip.log" 2>&1; then
        log "bpy installed in $(($(date +%s) - t0)) s ($(du -sh "$BPY_VENV" | cut -f1))"
    else
        ALEMBIC="bpy==$BPY_VERSION / $ALEMBIC3D not installable: $(grep -v '^WARNING' "$OUT/bpy-pip.log" | tail -n 2)"
    fi
fi
if [ ! -f "$ABC_SITE/.python-$BLENDER_PY" ]; then
    rm -rf "$ABC_SITE"
    "$PY" -m pip install -q --disable-pip-version-check --no-deps --only-binary=:all: \
        --python-version "$BLENDER_PY" --target "$ABC_SITE" "$ALEMBIC3D" >"$OUT/abc-pip.log" 2>&1 \
        && touch "$ABC_SITE/.python-$BLENDER_PY" \
        || loud "no $ALEMBIC3D for Debian's blender (Python $BLENDER_PY): $(grep -v '^WARNING' "$OUT/abc-pip.log" | tail -n 2)"
fi
[ "$ALEMBIC" = ok ] || loud "ALEMBIC NOT CHECKED: $ALEMBIC"
ABC=()
[ -f "$ABC_SITE/.python-$BLENDER_PY" ] && ABC=(--abc-site "$ABC_SITE")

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

CHECK=(--url "http://127.0.0.1:$PORT" --photo "$OUT/portrait.jpg" --strands "$STRANDS"
    --usd "$OUT/answer.usd" --usd-strands 1000)
show() { grep -E '^\[blender-check\]|^Blender [0-9]|Error' || true; }
rm -rf "$OUT/debian" "$OUT/bpy"   # no stale results.json
t0=$(date +%s)
blender -b --factory-startup --python-exit-code 1 --python tools/blender/check.py -- \
    "${CHECK[@]}" --glb "$OUT/answer.glb" --site "$SITE" "${ABC[@]}" "${SHOT[@]}" \
    --out "$OUT/debian" 2>&1 | show || true
RESULTS=("$OUT/debian/results.json")
log "Debian's blender: $(($(date +%s) - t0)) s"
if [ "$ALEMBIC" = ok ]; then
    # no --glb: the glTF importer of Blender 4.2 … 5.0 fails on a LINES primitive with
    # custom attributes of mixed widths for many Python hash seeds (docs/GROOM.md)
    t0=$(date +%s)
    "$BPY_VENV/bin/python" tools/blender/check.py -- "${CHECK[@]}" --out "$OUT/bpy" 2>&1 | show || true
    RESULTS+=("$OUT/bpy/results.json")
    log "bpy $BPY_VERSION: $(($(date +%s) - t0)) s"
fi
"$PY" - "$ALEMBIC" "${RESULTS[@]}" <<'PY'
import json, os, sys
alembic, paths = sys.argv[1], sys.argv[2:]
passed = failed = 0
verified = []
for path in paths:
    if not os.path.isfile(path):
        print(f"[blender-check] {path}: no results (the run stopped)")
        failed += 1
        continue
    r = json.load(open(path))
    bad = [k for k, v in r["checks"].items() if not v["ok"]]
    passed, failed = passed + len(r["checks"]) - len(bad), failed + len(bad) + (not r["checks"])
    if all(r["checks"].get(k, {}).get("ok") for k in ("alembic_count", "alembic_groom_attributes")):
        verified.append(f"Blender {r['blender']}")
    print(f"[blender-check] Blender {r['blender']}: {len(r['checks']) - len(bad)} passed, "
          f"{len(bad)} failed{': ' + ', '.join(bad) if bad else ''}; skipped: "
          f"{r.get('skipped') or 'none'}; not checked: {r['not_checked'] or 'none'}")
skipped = 0 if verified else 1
if verified:
    print(f"[blender-check] Alembic with the groom attributes written and read back in "
          f"{', '.join(verified)}")
else:
    bar = "!" * 78
    print(f"[blender-check] {bar}\n[blender-check] SKIPPED: Alembic export NOT verified "
          f"({'a run failed' if failed else alembic}); exit 77\n[blender-check] {bar}")
print(f"blender-check: {passed} passed, {failed} failed, {skipped} skipped")
sys.exit(1 if failed else 77 if skipped else 0)
PY
