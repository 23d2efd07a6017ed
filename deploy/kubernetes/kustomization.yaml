# kubectl apply -k deploy/kubernetes        (docs/SERVICE.md, "Scaling"; README.md here)
#
# The API keys Secret is not part of this: create it first (README.md), or the pods do
# not start. Set the image you pushed with `kustomize edit set image hairnet=REGISTRY/...`
# or the `images` entry below.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/name: hairnet
      app.kubernetes.io/part-of: hairnet
resources:
  - deployment.yaml
  - service.yaml
  - hpa.yaml
  - pdb.yaml
images:
  - name: hairnet
    newName: localhost/hairnet
    newTag: latest
