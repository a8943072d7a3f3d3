# Nodes by CPU (painting is the bulk of it): up quickly, down slowly. Every scale-down moves the
# removed node's sessions (their clients reconnect and the next node rebuilds them from the store),
# so it waits for 10 minutes of low load and then removes one node per 5 minutes. At most 10: the
# servers haproxy.yaml lists (node1..node10 = flexistickers-0..9).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: flexistickers
  labels:
    app.kubernetes.io/name: flexistickers
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: StatefulSet
    name: flexistickers
  minReplicas: 3
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 60
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
    scaleDown:
      stabilizationWindowSeconds: 600
      selectPolicy: Min
      policies:
        - type: Pods
          value: 1
          periodSeconds: 300
