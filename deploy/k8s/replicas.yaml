# ptsil-server replicas: a StatefulSet, so that each replica keeps its name (ptsil-0, ptsil-1,
# ...) and the balancer's consistent hash (balancer.yaml) keeps sending each dataset to the same
# one across restarts. Every replica mounts the shared store (store.yaml); the one that receives
# an ingest preprocesses it and writes its snapshot, the others load it on their first request.
#
# Sizing (README, "Scaling"): a READY dataset holds about 215 bytes per point resident, a view
# stream about 50 KiB, and preprocessing reserves 640 bytes per point of the cloud being
# preprocessed while it runs (one at a time per replica; at most 533 measured). The figures below
# hold 8 datasets of 10^6 points per replica (8 · 10^6 · 215 B = 1.72 GB) with one 10^6-point
# ingest running (0.64 GB reserved + 24 MB of points): 2.4 GB within the memory budget of
# 2.5 GB, which refuses uploads with RESOURCE_EXHAUSTED before the limit would kill the pod;
# plus 2000 streams (0.1 GB) and the process (20 MB): 3 GiB requested.
apiVersion: v1
kind: Service
metadata:
  name: ptsil-replicas
  labels:
    app.kubernetes.io/name: ptsil
spec:
  clusterIP: None  # headless: ptsil-N.ptsil-replicas resolve to the pods, for the balancer
  publishNotReadyAddresses: false
  selector:
    app.kubernetes.io/name: ptsil
    app.kubernetes.io/component: replica
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
    - name: metrics
      port: 9100
      targetPort: metrics
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: ptsil
  labels:
    app.kubernetes.io/name: ptsil
    app.kubernetes.io/component: replica
spec:
  serviceName: ptsil-replicas
  replicas: 3
  podManagementPolicy: Parallel  # replicas share nothing but the store: start them together
  selector:
    matchLabels:
      app.kubernetes.io/name: ptsil
      app.kubernetes.io/component: replica
  template:
    metadata:
      labels:
        app.kubernetes.io/name: ptsil
        app.kubernetes.io/component: replica
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      # SIGTERM: the server reports NOT_SERVING, lets calls end (5 s), then exits.
      terminationGracePeriodSeconds: 30
      initContainers:
        # The server reads tokens only from a file of mode 600 it can read; a Secret's files
        # belong to root, so they are copied into memory first.
        - name: tokens
          image: ptsil:latest
          command: ["install", "-m", "600", "/secrets/tokens", "/run/ptsil/tokens"]
          volumeMounts:
            - name: tokens-secret
              mountPath: /secrets
              readOnly: true
            - name: tokens
              mountPath: /run/ptsil
      containers:
        - name: ptsil-server
          image: ptsil:latest  # built from deploy/Dockerfile
          args:
            - --listen
            - 0.0.0.0:50051
            - --insecure  # plaintext inside the cluster: the balancer terminates TLS
            - --auth-tokens
            - /run/ptsil/tokens
            - --no-demo
            - --store
            - /store
            - --threads
            - "2"
            - --memory-budget
            - "2500000000"
            - --metrics-listen
            - 0.0.0.0:9100
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9100
          # Kubernetes' gRPC probes (GA since 1.27) ask grpc.health.v1, which needs no token.
          readinessProbe:
            grpc:
              port: 50051
              service: ptsil.v1.Silhouettes
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 50051
            initialDelaySeconds: 10
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: "2"
              memory: 3Gi
            limits:
              memory: 3Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: store
              mountPath: /store
            - name: tokens
              mountPath: /run/ptsil
              readOnly: true
      volumes:
        - name: store
          persistentVolumeClaim:
            claimName: ptsil-store
        # kubectl create secret generic ptsil-tokens --from-file=tokens=./tokens
        # (one "ROLE TOKEN" per line, see ptsil-server --help)
        - name: tokens-secret
          secret:
            secretName: ptsil-tokens
            defaultMode: 0440
        - name: tokens
          emptyDir:
            medium: Memory
            sizeLimit: 1Mi
---
# Voluntary disruptions (node drains, upgrades) take one replica at a time: its datasets move to
# the next replicas on the hash ring, which load them from the store, and its viewers reconnect.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: ptsil
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: ptsil
      app.kubernetes.io/component: replica
