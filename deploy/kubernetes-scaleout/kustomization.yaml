# Several nodes on one PostgreSQL store behind HAProxy (deploy/README.md "Scale-out"):
#   kubectl create secret generic flexistickers-postgres \
#     --from-literal=dsn='postgresql://flexistickers:PASSWORD@db.example.com:5432/flexistickers'
#   kubectl apply -k deploy/kubernetes-scaleout
# The single-node manifests (SQLite on a volume) are deploy/kubernetes; use one or the other.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - configmap.yaml
  - haproxy.yaml
  - hpa.yaml
  - pdb.yaml
  - service.yaml
  - statefulset.yaml
images:
  - name: flexistickers
    newTag: 0.1.0
  - name: haproxy
    newTag: "2.6"
