# The nodes' governing Service: headless, so that every pod has a stable DNS name
# (flexistickers-0.flexistickers-nodes, ...), which haproxy.yaml's servers name. Only ready pods
# are published. Clients use the Service `flexistickers` in front of HAProxy (haproxy.yaml).
apiVersion: v1
kind: Service
metadata:
  name: flexistickers-nodes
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
