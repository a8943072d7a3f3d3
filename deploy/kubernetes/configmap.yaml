# The server's whole configuration: one key per `flexistickers serve` flag, the environment variable
# it reads (the StatefulSet loads them all with envFrom). An empty value is the same as unset (the
# flag's default); lists are comma-separated. The token is not here: it comes from the Secret
# `flexistickers` (key `token`), see statefulset.yaml. A change takes effect on the next start:
#   kubectl rollout restart statefulset/flexistickers
apiVersion: v1
kind: ConfigMap
metadata:
  name: flexistickers
  labels:
    app.kubernetes.io/name: flexistickers
data:
  # Every interface of the pod (the kubelet probes the pod IP), on the port the Service targets.
  FLEXI_HOST: "0.0.0.0"
  FLEXI_PORT: "8080"
  # The PersistentVolumeClaim `data`, mounted here by the StatefulSet.
  FLEXI_DATA: /var/lib/flexistickers
  # The shared PostgreSQL store instead of SQLite in FLEXI_DATA, postgresql://user@host:port/db;
  # empty: SQLite. Credentials do not belong here: a password file from a Secret (PGPASSFILE), or
  # the whole variable from a Secret like the token.
  FLEXI_STORE: ""
  # This node's id in the session leases (several nodes on one PostgreSQL store); empty: "local"
  # with SQLite. The lease lasts this many seconds (deploy/kubernetes-scaleout for several nodes).
  FLEXI_NODE_ID: ""
  FLEXI_LEASE_SECONDS: "10"
  # Empty: the image's installed editor, /usr/share/flexistickers/web.
  FLEXI_WEB: ""
  # Origins allowed to open a WebSocket (comma-separated); empty: any. Set it to the public origin.
  FLEXI_ALLOW_ORIGINS: ""
  FLEXI_RENDERER: auto
  FLEXI_ATLAS_SIZE: "1024"
  # Threads: match them to the CPU request below (statefulset.yaml). FLEXI_RENDER_THREADS "0" would
  # size the painters to the node's CPUs, which a pod without a cpuset does not get.
  FLEXI_WORKERS: "4"
  FLEXI_RENDER_THREADS: "1"
  FLEXI_MAX_UPLOAD_BYTES: "268435456"
  FLEXI_MAX_FACES: "2000000"
  FLEXI_MAX_SESSIONS: "64"
  FLEXI_MESSAGES_PER_SECOND: "200"
  # "1": no demo session on an empty store.
  FLEXI_NO_DEMO: ""
  # Delete sessions idle for longer than this (90s, 15m, 12h, 30d); "0" keeps them forever.
  FLEXI_SESSION_TTL: "0"
  # A session snapshot (and journal compaction) every this many edits, or once the journal since
  # the last one holds this many bytes ("0": not by that measure).
  FLEXI_SNAPSHOT_EVERY: "1000"
  FLEXI_SNAPSHOT_TAIL_BYTES: "1048576"
  FLEXI_MAX_CONNECTIONS_PER_ADDRESS: "256"
  FLEXI_MAX_WEBSOCKETS_PER_ADDRESS: "128"
  # The ingress controller's pod addresses when they are stable (comma-separated IP literals):
  # exempt from the per-address limits, and their X-Forwarded-For names the client.
  FLEXI_TRUST_PROXY: ""
  FLEXI_MAX_WS_QUEUED_BYTES: "268435456"
  # After SIGTERM (which comes after the preStop sleep): /readyz answers 503 for this long while
  # everything is still served, then the drain (at most FLEXI_DRAIN_TIMEOUT s) begins.
  FLEXI_SHUTDOWN_DELAY: "0"
  FLEXI_DRAIN_TIMEOUT: "10"
