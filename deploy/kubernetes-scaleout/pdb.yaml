# Voluntary disruptions (node drains, cluster upgrades) take one node at a time: its sessions move
# to the others (lease released at the end of its drain) before the next one goes. HAProxy keeps
# at least one replica.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: flexistickers
  labels:
    app.kubernetes.io/name: flexistickers
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: flexistickers
      app.kubernetes.io/component: server
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: flexistickers-haproxy
  labels:
    app.kubernetes.io/name: flexistickers
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: flexistickers
      app.kubernetes.io/component: balancer
