# kubectl apply -k deploy/kubernetes   (or -f each file listed here, in this order)
# Point `images` at the registry the cluster pulls from, e.g.
#   kustomize edit set image flexistickers=registry.example.com/flexistickers:0.1.0
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - configmap.yaml
  - service.yaml
  - statefulset.yaml
images:
  - name: flexistickers
    newTag: 0.1.0
