# Two Services select the one pod. `flexistickers` is what clients (an Ingress, other pods) use:
# only a ready pod is behind it, and a terminating one is taken out before its SIGTERM (preStop in
# statefulset.yaml). `flexistickers-headless` is the StatefulSet's governing Service (stable DNS
# name flexistickers-0.flexistickers-headless).
apiVersion: v1
kind: Service
metadata:
  name: flexistickers
  labels:
    app.kubernetes.io/name: flexistickers
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: flexistickers
    app.kubernetes.io/component: server
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
---
apiVersion: v1
kind: Service
metadata:
  name: flexistickers-headless
  labels:
    app.kubernetes.io/name: flexistickers
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: flexistickers
    app.kubernetes.io/component: server
  ports:
    - name: http
      port: 8080
      targetPort: http
      protocol: TCP
