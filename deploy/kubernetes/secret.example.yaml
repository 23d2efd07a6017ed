# The API keys (HAIRNET_API_KEYS: comma-separated, each at least 16 printable ASCII
# characters). An example only, not in kustomization.yaml: keep real keys out of git and
# create the Secret from them, e.g.
#   kubectl create secret generic hairnet-api-keys \
#       --from-literal=api-keys="$(openssl rand -hex 24),$(openssl rand -hex 24)"
# An empty value turns keys off (every API path open): only behind your own auth.
apiVersion: v1
kind: Secret
metadata:
  name: hairnet-api-keys
  labels:
    app.kubernetes.io/name: hairnet
type: Opaque
stringData:
  api-keys: "replace-me-with-a-long-random-key,and-another-long-random-key"
