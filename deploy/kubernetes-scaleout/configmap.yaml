# The nodes' configuration: one key per `flexistickers serve` flag but those that differ per pod or
# are secret, which statefulset.yaml sets: FLEXI_NODE_ID (the pod's name), FLEXI_STORE (the
# PostgreSQL DSN, from the Secret flexistickers-postgres), FLEXI_TOKEN (optional Secret). An empty
# value is the flag's default.
apiVersion: v1
kind: ConfigMap
metadata:
  name: flexistickers-scaleout
  labels:
    app.kubernetes.io/name: flexistickers
data:
  FLEXI_HOST: "0.0.0.0"
  FLEXI_PORT: "8080"
  # Not used with FLEXI_STORE (everything is in PostgreSQL); /tmp is the pod's emptyDir.
  FLEXI_DATA: /tmp/flexistickers-data
  # A dead node's sessions are taken over once their leases expire: the failover time's bulk.
  FLEXI_LEASE_SECONDS: "10"
  FLEXI_WEB: ""
  FLEXI_ALLOW_ORIGINS: ""
  FLEXI_RENDERER: auto
  FLEXI_ATLAS_SIZE: "1024"
  FLEXI_WORKERS: "4"
  FLEXI_RENDER_THREADS: "1"
  FLEXI_MAX_UPLOAD_BYTES: "268435456"
  FLEXI_MAX_FACES: "2000000"
  # Live sessions per node; the store holds any number.
  FLEXI_MAX_SESSIONS: "64"
  FLEXI_MESSAGES_PER_SECOND: "200"
  # Nodes starting together on an empty store would each make one.
  FLEXI_NO_DEMO: "1"
  FLEXI_SESSION_TTL: "0"
  FLEXI_SNAPSHOT_EVERY: "1000"
  FLEXI_SNAPSHOT_TAIL_BYTES: "1048576"
  # Every client arrives through HAProxy: the per-address limits would count the balancer. Its
  # pod addresses are not stable, so these are raised instead of naming it in FLEXI_TRUST_PROXY.
  FLEXI_MAX_CONNECTIONS_PER_ADDRESS: "0"
  FLEXI_MAX_WEBSOCKETS_PER_ADDRESS: "0"
  FLEXI_TRUST_PROXY: ""
  FLEXI_MAX_WS_QUEUED_BYTES: "268435456"
  # After SIGTERM: /readyz 503 for 5 s while everything is still served, so that HAProxy's checks
  # (every 1 s, down after 3) take the node out; then the drain, at whose end every session still
  # here is snapshotted and its lease released, so another node takes it over at once.
  FLEXI_SHUTDOWN_DELAY: "5"
  FLEXI_DRAIN_TIMEOUT: "10"
