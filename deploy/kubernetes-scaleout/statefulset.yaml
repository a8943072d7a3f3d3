# The nodes: a StatefulSet for the stable names flexistickers-0, -1, ... that HAProxy hashes on
# (haproxy.yaml: server nodeK is flexistickers-(K-1)) and that are the nodes' lease ids
# (FLEXI_NODE_ID), so a restarted pod takes its own sessions back at once. No volume: the sessions
# are in PostgreSQL. Pods start and stop in parallel (no ordering needed).
#
# Stopping a node (rollout, scale-down, eviction), in order:
#   1. preStop sleeps 5 s while the pod leaves the headless Service's DNS;
#   2. SIGTERM: /readyz answers 503 for FLEXI_SHUTDOWN_DELAY (5 s) while everything is still
#      served, so HAProxy marks the node down (3 failed checks, 1 s apart) and closes its
#      connections: the clients reconnect, the hash sends them to other nodes, which answer 503 /
#      close 4503 until the sessions are free;
#   3. the drain (at most FLEXI_DRAIN_TIMEOUT, 10 s), at whose end the node snapshots every session
#      it still holds and releases their leases: the other nodes claim them on the clients' next
#      try, without waiting for the lease to expire;
#   4. SIGKILL only at terminationGracePeriodSeconds (60 s). Should it come to that, the leases
#      expire after FLEXI_LEASE_SECONDS and nothing acknowledged is lost either.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: flexistickers
  labels:
    app.kubernetes.io/name: flexistickers
    app.kubernetes.io/component: server
spec:
  # The HorizontalPodAutoscaler (hpa.yaml) owns the count from here on.
  replicas: 3
  serviceName: flexistickers-nodes
  podManagementPolicy: Parallel
  updateStrategy:
    type: RollingUpdate
  selector:
    matchLabels:
      app.kubernetes.io/name: flexistickers
      app.kubernetes.io/component: server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: flexistickers
        app.kubernetes.io/component: server
    spec:
      terminationGracePeriodSeconds: 60
      enableServiceLinks: false
      automountServiceAccountToken: false
      # Nodes on different machines where there are several: one machine failing takes one node.
      affinity:
        podAntiAffinity:
          preferredDuringSchedulingIgnoredDuringExecution:
            - weight: 100
              podAffinityTerm:
                topologyKey: kubernetes.io/hostname
                labelSelector:
                  matchLabels:
                    app.kubernetes.io/name: flexistickers
                    app.kubernetes.io/component: server
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: flexistickers
          image: flexistickers:0.1.0
          imagePullPolicy: IfNotPresent
          args: ["serve"]
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          envFrom:
            - configMapRef:
                name: flexistickers-scaleout
          env:
            # The pod's stable name: its lease id.
            - name: FLEXI_NODE_ID
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            # kubectl create secret generic flexistickers-postgres --from-literal=dsn=postgresql://...
            - name: FLEXI_STORE
              valueFrom:
                secretKeyRef:
                  name: flexistickers-postgres
                  key: dsn
            - name: FLEXI_TOKEN
              valueFrom:
                secretKeyRef:
                  name: flexistickers
                  key: token
                  optional: true
            - name: XDG_CACHE_HOME
              value: /tmp/.cache
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            timeoutSeconds: 2
            failureThreshold: 60
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          # 503 while PostgreSQL is unreachable and while draining (FLEXI_SHUTDOWN_DELAY).
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 2
            timeoutSeconds: 2
            failureThreshold: 2
            successThreshold: 1
          lifecycle:
            preStop:
              exec:
                command: ["sleep", "5"]
          resources:
            # The HPA's utilization is relative to this request.
            requests:
              cpu: "1"
              memory: 1Gi
              ephemeral-storage: 1Gi
            limits:
              memory: 4Gi
              ephemeral-storage: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 2Gi
