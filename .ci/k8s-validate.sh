#!/usr/bin/env bash
# Kubernetes manifests (deploy/kubernetes/): every resource against the OpenAPI schemas of
# Kubernetes $K8S_VERSION with kubernetes-validate (offline: the schemas ship in the wheel),
# strict (an unknown field is an error); then what a schema cannot see: the files the
# kustomization names exist, the selectors match the pod labels, the CPU request equals
# HAIRNET_WORKERS, the grace period covers preStop + drain, the probes hit /readyz and
# /healthz. Seconds; its own virtual environment under build/.
set -euo pipefail
cd "$(dirname "$0")/.."
KV_VERSION=1.37.0      # kubernetes-validate on PyPI
K8S_VERSION=1.37.0     # the newest schema set it ships
VENV=build/k8s-validate
if [ ! -x "$VENV/bin/kubernetes-validate" ] \
        || ! "$VENV/bin/kubernetes-validate" --version 2>&1 | grep -q "$KV_VERSION"; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install -q --disable-pip-version-check "kubernetes-validate==$KV_VERSION"
fi
files=$(ls deploy/kubernetes/*.yaml | grep -v '/kustomization.yaml$')
# shellcheck disable=SC2086
"$VENV/bin/kubernetes-validate" --strict --quiet -k "$K8S_VERSION" $files
echo "[k8s-validate] kubernetes-validate $KV_VERSION, Kubernetes $K8S_VERSION, strict:" \
    "$(wc -w <<<"$files") files valid"
"$VENV/bin/python" - <<'PY'
import re
from pathlib import Path

import yaml

d = Path("deploy/kubernetes")
docs = {p.name: yaml.safe_load(p.read_text()) for p in sorted(d.glob("*.yaml"))}
kust = docs.pop("kustomization.yaml")
errors = [f"kustomization.yaml names {r}, which is missing" for r in kust["resources"]
          if not (d / r).is_file()]
dep = docs["deployment.yaml"]
pod = dep["spec"]["template"]
labels = pod["metadata"]["labels"]
c = pod["spec"]["containers"][0]
env = {e["name"]: e.get("value") for e in c["env"]}


def sub(selector: dict, name: str) -> None:
    if any(labels.get(k) != v for k, v in selector.items()):
        errors.append(f"{name}: selector {selector} does not match the pod labels {labels}")


sub(dep["spec"]["selector"]["matchLabels"], "deployment")
sub(docs["service.yaml"]["spec"]["selector"], "service")
sub(docs["pdb.yaml"]["spec"]["selector"]["matchLabels"], "pdb")
if str(c["resources"]["requests"]["cpu"]) != env["HAIRNET_WORKERS"]:
    errors.append("the CPU request is not HAIRNET_WORKERS")
pre = c["lifecycle"]["preStop"]["exec"]["command"]
pre_s = float(pre[-1]) if pre[0] == "sleep" else 0.0
need = pre_s + float(env["HAIRNET_DRAIN_TIMEOUT_S"])
if pod["spec"]["terminationGracePeriodSeconds"] <= need:
    errors.append(f"terminationGracePeriodSeconds must exceed preStop + drain ({need:.0f} s)")
if c["readinessProbe"]["httpGet"]["path"] != "/readyz":
    errors.append("readiness must probe /readyz")
if c["livenessProbe"]["httpGet"]["path"] != "/healthz":
    errors.append("liveness must probe /healthz")
if not c["securityContext"].get("readOnlyRootFilesystem"):
    errors.append("the root filesystem must be read-only")
if not any(m["mountPath"] == "/tmp" for m in c["volumeMounts"]):
    errors.append("/tmp must be a volume (emptyDir)")
keys = [e for e in c["env"] if e["name"] == "HAIRNET_API_KEYS"]
if not keys or "secretKeyRef" not in keys[0].get("valueFrom", {}):
    errors.append("HAIRNET_API_KEYS must come from a Secret")
for name in ("hpa.yaml", "hpa-queue-depth.yaml"):
    if docs[name]["spec"]["scaleTargetRef"]["name"] != dep["metadata"]["name"]:
        errors.append(f"{name} scales another Deployment")
secret = docs["secret.example.yaml"]
ref = keys[0]["valueFrom"]["secretKeyRef"] if keys else {}
if secret["metadata"]["name"] != ref.get("name") or ref.get("key") not in secret["stringData"]:
    errors.append("secret.example.yaml is not the Secret the Deployment reads")
if not re.fullmatch(r"[0-9]+", env["HAIRNET_WORKERS"] or ""):
    errors.append("HAIRNET_WORKERS must be a whole number")
for e in errors:
    print("[k8s-validate] FAIL:", e)
if errors:
    raise SystemExit(1)
print(f"[k8s-validate] OK: {len(docs)} manifests valid and consistent")
PY
