# One replica of `flexistickers serve` with its SQLite store on a PersistentVolumeClaim. One, not
# more: the store is one SQLite file on a ReadWriteOnce volume, and a session's live state (engine,
# WebSockets) is in that one process. A StatefulSet so that an update replaces the pod (the old
# one is gone before the new one starts: never two writers on the volume) and the claim stays.
#
# Stopping (rollout, eviction, node drain), in order:
#   1. the pod turns Terminating: the endpoints controller takes it out of the Service, which
#      kube-proxy and ingress controllers pick up within seconds, while
#   2. preStop sleeps 10 s, the server still serving everything, so that nothing is sent to a
#      closed port while that spreads;
#   3. SIGTERM: the server stops accepting (readiness fails from then on), writes the answers in
#      flight, closes WebSockets 1001 "going away" (the editor reconnects to the next pod), and
#      tears down what is left after 10 s (drain_timeout), then exits once running handlers end;
#   4. SIGKILL only at terminationGracePeriodSeconds (60 s), well after 10 + 10 s.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: flexistickers
  labels:
    app.kubernetes.io/name: flexistickers
    app.kubernetes.io/component: server
spec:
  replicas: 1
  serviceName: flexistickers-headless
  podManagementPolicy: OrderedReady
  updateStrategy:
    type: RollingUpdate
  persistentVolumeClaimRetentionPolicy:
    whenDeleted: Retain
    whenScaled: Retain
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
      # No FLEXISTICKERS_SERVICE_HOST & co. in the environment: the configuration is the ConfigMap.
      enableServiceLinks: false
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        # The volume is made writable for the image's user (uid/gid 10001).
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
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
          # Every flag as an environment variable: the ConfigMap holds all but the token.
          envFrom:
            - configMapRef:
                name: flexistickers
          env:
            # kubectl create secret generic flexistickers --from-literal=token=...  (optional: without
            # the Secret the REST API needs no token)
            - name: FLEXI_TOKEN
              valueFrom:
                secretKeyRef:
                  name: flexistickers
                  key: token
                  optional: true
            - name: XDG_CACHE_HOME
              value: /tmp/.cache
          # The first start on an empty store creates and paints the demo session before it listens.
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            timeoutSeconds: 2
            failureThreshold: 150
          # Answered by the transport's I/O thread: alive even while every worker paints.
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          # The store answers. Fails once SIGTERM has closed the listener (draining).
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
            successThreshold: 1
          lifecycle:
            preStop:
              exec:
                command: ["sleep", "10"]
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
              ephemeral-storage: 1Gi
            limits:
              # Painting and uploads (FLEXI_MAX_UPLOAD_BYTES, FLEXI_MAX_FACES) need headroom; no
              # CPU limit, so that paints are not throttled.
              memory: 4Gi
              ephemeral-storage: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/flexistickers
            # Image decoding and the OBJ export write short-lived files under /tmp.
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 2Gi
  volumeClaimTemplates:
    - metadata:
        name: data
        labels:
          app.kubernetes.io/name: flexistickers
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
