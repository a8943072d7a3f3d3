# HAProxy as the entry (the Service `flexistickers`): two replicas with the same configuration, so
# the same ring (fixed server ids and names), whichever one a client reaches.
apiVersion: v1
kind: ConfigMap
metadata:
  name: flexistickers-haproxy
  labels:
    app.kubernetes.io/name: flexistickers
data:
  haproxy.cfg: |
    # deploy/haproxy/haproxy.cfg with the StatefulSet's pods as servers: nodeK is
    # flexistickers-(K-1), resolved through the cluster DNS at run time. Ten, the HPA's maximum: a
    # pod that does not exist (yet) does not resolve and stays out of the ring (init-addr none),
    # one that appears joins it and takes over 1/n of the sessions.
    global
        log stdout format raw local0 info
        maxconn 4000

    resolvers cluster
        parse-resolv-conf
        hold valid 5s
        hold nx 5s
        hold obsolete 30s

    defaults
        mode http
        log global
        option httplog
        option dontlognull
        option forwardfor
        timeout connect 3s
        timeout client 60s
        timeout server 60s
        timeout tunnel 1h
        timeout client-fin 5s
        timeout http-request 10s
        timeout http-keep-alive 10s
        timeout queue 10s
        # A check answered later than this counts as failed: generous, a busy node (painting) answers
        # /readyz from its worker pool.
        timeout check 3s
        retries 2
        option redispatch 1
        default-server inter 1s fall 3 rise 2 on-marked-down shutdown-sessions resolvers cluster init-addr none

    frontend flexistickers
        bind :8080
        acl session_path path_reg ^/v1/sessions/[^/]+
        use_backend by_session if session_path
        default_backend any_node

    frontend health
        bind :8404
        http-request return status 200 content-type text/plain string "ok" if { path /healthz }

    backend by_session
        balance hash path,field(4,/)
        hash-type consistent
        option httpchk
        http-check send meth GET uri /readyz
        http-check expect status 200
        server node1 flexistickers-0.flexistickers-nodes:8080 id 1 check
        server node2 flexistickers-1.flexistickers-nodes:8080 id 2 check
        server node3 flexistickers-2.flexistickers-nodes:8080 id 3 check
        server node4 flexistickers-3.flexistickers-nodes:8080 id 4 check
        server node5 flexistickers-4.flexistickers-nodes:8080 id 5 check
        server node6 flexistickers-5.flexistickers-nodes:8080 id 6 check
        server node7 flexistickers-6.flexistickers-nodes:8080 id 7 check
        server node8 flexistickers-7.flexistickers-nodes:8080 id 8 check
        server node9 flexistickers-8.flexistickers-nodes:8080 id 9 check
        server node10 flexistickers-9.flexistickers-nodes:8080 id 10 check

    backend any_node
        balance roundrobin
        server node1 flexistickers-0.flexistickers-nodes:8080 id 1 track by_session/node1
        server node2 flexistickers-1.flexistickers-nodes:8080 id 2 track by_session/node2
        server node3 flexistickers-2.flexistickers-nodes:8080 id 3 track by_session/node3
        server node4 flexistickers-3.flexistickers-nodes:8080 id 4 track by_session/node4
        server node5 flexistickers-4.flexistickers-nodes:8080 id 5 track by_session/node5
        server node6 flexistickers-5.flexistickers-nodes:8080 id 6 track by_session/node6
        server node7 flexistickers-6.flexistickers-nodes:8080 id 7 track by_session/node7
        server node8 flexistickers-7.flexistickers-nodes:8080 id 8 track by_session/node8
        server node9 flexistickers-8.flexistickers-nodes:8080 id 9 track by_session/node9
        server node10 flexistickers-9.flexistickers-nodes:8080 id 10 track by_session/node10
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: flexistickers-haproxy
  labels:
    app.kubernetes.io/name: flexistickers
    app.kubernetes.io/component: balancer
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: flexistickers
      app.kubernetes.io/component: balancer
  template:
    metadata:
      labels:
        app.kubernetes.io/name: flexistickers
        app.kubernetes.io/component: balancer
      annotations:
        # Bump to roll the balancers after editing the ConfigMap.
        flexistickers/haproxy-config: "1"
    spec:
      enableServiceLinks: false
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 99
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: haproxy
          image: haproxy:2.6
          imagePullPolicy: IfNotPresent
          args: ["-f", "/usr/local/etc/haproxy/haproxy.cfg"]
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
            - name: health
              containerPort: 8404
              protocol: TCP
          readinessProbe:
            httpGet:
              path: /healthz
              port: health
            periodSeconds: 2
            failureThreshold: 2
          livenessProbe:
            httpGet:
              path: /healthz
              port: health
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: 250m
              memory: 128Mi
            limits:
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /usr/local/etc/haproxy
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: flexistickers-haproxy
---
# What clients (an external load balancer, other pods) use: the HAProxy replicas.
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
    app.kubernetes.io/component: balancer
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
