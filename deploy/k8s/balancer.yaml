# The gRPC balancer in front of the replicas: HAProxy with the same routing as the local cluster
# (deploy/cluster/haproxy.cfg.in): HTTP/2 end to end, a consistent hash on the x-ptsil-dataset
# header every client call about a dataset carries, round-robin for calls without it
# (ListDatasets, health), a replica out of the ring as soon as its connections are refused.
# Clients reach it through the Service `ptsil` below. TLS: terminate here (uncomment the
# `bind :50443 ssl ...` line and mount a Secret with the PEM certificate and key); the hop to the
# replicas stays plaintext inside the cluster network. Tokens pass through untouched.
apiVersion: v1
kind: ConfigMap
metadata:
  name: ptsil-haproxy
  labels:
    app.kubernetes.io/name: ptsil
    app.kubernetes.io/component: balancer
data:
  haproxy.cfg: |
    global
        log stdout format raw local0 notice

    resolvers cluster
        parse-resolv-conf
        hold valid 10s

    defaults
        mode http
        log global
        timeout connect 2s
        timeout client 1h
        timeout server 1h
        timeout http-request 10s
        retries 2
        option redispatch 1
        retry-on conn-failure empty-response

    frontend ptsil
        bind :50051 proto h2
        # bind :50443 ssl crt /etc/haproxy/tls/tls.pem alpn h2
        default_backend replicas

    frontend health
        bind :8405
        monitor-uri /healthz

    backend replicas
        balance hdr(x-ptsil-dataset)
        hash-type consistent
        default-server proto h2 check inter 1s fall 2 rise 2 resolvers cluster init-addr last,libc,none
        # One line per StatefulSet replica (replicas.yaml, `replicas: 3`); the namespace is
        # `default`, change it if you deploy elsewhere.
        server ptsil-0 ptsil-0.ptsil-replicas.default.svc.cluster.local:50051
        server ptsil-1 ptsil-1.ptsil-replicas.default.svc.cluster.local:50051
        server ptsil-2 ptsil-2.ptsil-replicas.default.svc.cluster.local:50051
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: ptsil-balancer
  labels:
    app.kubernetes.io/name: ptsil
    app.kubernetes.io/component: balancer
spec:
  replicas: 2  # each hashes the same way: clients may use either
  selector:
    matchLabels:
      app.kubernetes.io/name: ptsil
      app.kubernetes.io/component: balancer
  template:
    metadata:
      labels:
        app.kubernetes.io/name: ptsil
        app.kubernetes.io/component: balancer
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 99
      containers:
        - name: haproxy
          image: haproxy:2.6  # the version Debian 12 ships
          args: ["-f", "/usr/local/etc/haproxy/haproxy.cfg"]
          ports:
            - name: grpc
              containerPort: 50051
            - name: health
              containerPort: 8405
          readinessProbe:
            httpGet:
              path: /healthz
              port: health
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /healthz
              port: health
            periodSeconds: 10
          resources:
            requests:
              cpu: 500m
              memory: 128Mi
            limits:
              memory: 256Mi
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
            name: ptsil-haproxy
---
apiVersion: v1
kind: Service
metadata:
  name: ptsil
  labels:
    app.kubernetes.io/name: ptsil
spec:
  selector:
    app.kubernetes.io/name: ptsil
    app.kubernetes.io/component: balancer
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
