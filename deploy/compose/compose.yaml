# The scale-out topology on one Docker host (deploy/README.md "Scale-out"): PostgreSQL with its data
# in a named volume, three `flexistickers serve` nodes on it, HAProxy (deploy/haproxy/haproxy.cfg)
# in front on port 8080. From the repository root:
#   docker build -f deploy/Dockerfile -t flexistickers:0.1.0 .
#   POSTGRES_PASSWORD=change-me docker compose -f deploy/compose/compose.yaml up -d
#   curl http://localhost:8080/readyz
# One host is one failure domain: this is for trying the topology (and failing a node with
# `docker compose kill node2`), not for surviving a machine; deploy/kubernetes-scaleout is.
name: flexistickers

x-node: &node
  image: flexistickers:0.1.0
  restart: unless-stopped
  # SIGTERM drains (FLEXI_SHUTDOWN_DELAY, then up to 10 s) and releases the node's leases.
  stop_grace_period: 30s
  depends_on:
    postgres:
      condition: service_healthy
  environment: &node-env
    FLEXI_STORE: postgresql://flexistickers:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/flexistickers
    FLEXI_LEASE_SECONDS: "10"
    FLEXI_NO_DEMO: "1"
    FLEXI_SHUTDOWN_DELAY: "3"
    # Every client comes through HAProxy: no per-address limits on its one address.
    FLEXI_MAX_CONNECTIONS_PER_ADDRESS: "0"
    FLEXI_MAX_WEBSOCKETS_PER_ADDRESS: "0"

services:
  postgres:
    image: postgres:15
    restart: unless-stopped
    environment:
      POSTGRES_USER: flexistickers
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
      POSTGRES_DB: flexistickers
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "flexistickers", "-d", "flexistickers"]
      interval: 2s
      timeout: 2s
      retries: 30

  # The node ids are the service names: stable across restarts, so a restarted node takes its
  # own sessions back at once.
  node1:
    <<: *node
    environment:
      <<: *node-env
      FLEXI_NODE_ID: node1
  node2:
    <<: *node
    environment:
      <<: *node-env
      FLEXI_NODE_ID: node2
  node3:
    <<: *node
    environment:
      <<: *node-env
      FLEXI_NODE_ID: node3

  haproxy:
    image: haproxy:2.6
    restart: unless-stopped
    depends_on: [node1, node2, node3]
    environment:
      BALANCER_LISTEN: ":8080"
      NODE1_ADDR: node1:8080
      NODE2_ADDR: node2:8080
      NODE3_ADDR: node3:8080
    volumes:
      - ../haproxy/haproxy.cfg:/usr/local/etc/haproxy/haproxy.cfg:ro
    ports:
      - "8080:8080"

volumes:
  pgdata:
