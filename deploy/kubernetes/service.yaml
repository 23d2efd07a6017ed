# One address for all ready replicas: only pods whose /readyz answers 200 get traffic, so
# a loading or draining replica is out of the rotation (Deployment readinessProbe).
apiVersion: v1
kind: Service
metadata:
  name: hairnet
  labels:
    app.kubernetes.io/name: hairnet
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: hairnet
    app.kubernetes.io/component: api
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
