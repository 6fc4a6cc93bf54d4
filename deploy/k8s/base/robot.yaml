# One pod per robot: the sim and its cerebellum share the pod (and so loopback),
# because the 10 Hz safety loop must never depend on a network hop to its robot.
# Pods are robot-0 .. robot-(N-1); the headless Service gives each a stable DNS name
# robot-<i>.robot.<namespace>.svc for the gateway.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: robot
  labels:
    app.kubernetes.io/name: robot
spec:
  serviceName: robot
  replicas: 1
  podManagementPolicy: Parallel  # robots are independent: start them all at once
  selector:
    matchLabels:
      app.kubernetes.io/name: robot
  template:
    metadata:
      labels:
        app.kubernetes.io/name: robot
        cerebra.dev/role: robot
    spec:
      automountServiceAccountToken: false
      enableServiceLinks: false  # no SIM_PORT-style env injected into our SIM_/CEREBELLUM_ namespace
      terminationGracePeriodSeconds: 15
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: sim
          image: cerebra/sim:latest
          imagePullPolicy: IfNotPresent
          env:
            - name: SIM_HOST
              value: 0.0.0.0
            - name: SIM_GRPC_PORT
              value: "50051"
            - name: SIM_METRICS_PORT
              value: "9101"
            - name: SIM_CLOCK
              value: realtime
            - name: MUJOCO_GL
              value: egl
            - name: MPLCONFIGDIR
              value: /tmp/matplotlib
            - name: XDG_CACHE_HOME
              value: /tmp/cache
            - name: HOME
              value: /tmp
          ports:
            - name: grpc-sim
              containerPort: 50051
            - name: metrics-sim
              containerPort: 9101
          startupProbe:
            httpGet:
              path: /healthz
              port: metrics-sim
            periodSeconds: 2
            failureThreshold: 30
          livenessProbe:
            httpGet:
              path: /healthz
              port: metrics-sim
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /readyz
              port: metrics-sim
            periodSeconds: 5
            timeoutSeconds: 2
          # Measured ~0.10 cores, ~207 MB RSS (cerebra bench fleet, docs/scaling.md); the CPU limit
          # stays high so rendering and start-up bursts are never CFS-throttled.
          resources:
            requests:
              cpu: 150m
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
        - name: cerebellum
          image: cerebra/cerebellum:latest
          imagePullPolicy: IfNotPresent
          env:
            - name: CEREBELLUM_HOST
              value: 0.0.0.0
            - name: CEREBELLUM_GRPC_PORT
              value: "50052"
            - name: CEREBELLUM_METRICS_PORT
              value: "9102"
            - name: CEREBELLUM_SIM_ADDR
              value: 127.0.0.1:50051  # the sim in this pod
            - name: CEREBELLUM_BRAIN_URL
              value: http://brain:8000
            - name: CEREBELLUM_TASK_STATE_FILE  # on the pod's emptyDir: kept across container restarts
              value: /tmp/cerebra-tasks.json
            - name: MPLCONFIGDIR
              value: /tmp/matplotlib
            - name: HOME
              value: /tmp
          ports:
            - name: grpc-cbl
              containerPort: 50052
            - name: metrics-cbl
              containerPort: 9102
          startupProbe:
            httpGet:
              path: /healthz
              port: metrics-cbl
            periodSeconds: 2
            failureThreshold: 30
          livenessProbe:
            httpGet:
              path: /healthz
              port: metrics-cbl
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /readyz
              port: metrics-cbl
            periodSeconds: 5
            timeoutSeconds: 2
          # Measured ~0.024 cores, ~100 MB RSS (docs/scaling.md).
          resources:
            requests:
              cpu: 50m
              memory: 128Mi
            limits:
              cpu: 500m
              memory: 256Mi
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
            sizeLimit: 64Mi
---
# Headless: stable per-robot DNS names (robot-0.robot, robot-1.robot, ...) for the gateway.
apiVersion: v1
kind: Service
metadata:
  name: robot
  labels:
    app.kubernetes.io/name: robot
spec:
  clusterIP: None
  publishNotReadyAddresses: true  # the gateway should see a robot that is starting, and say so
  selector:
    app.kubernetes.io/name: robot
  ports:
    - name: grpc-sim
      port: 50051
      targetPort: grpc-sim
    - name: grpc-cbl
      port: 50052
      targetPort: grpc-cbl
---
# Two metrics Services because the prometheus.io/* annotation convention names one port
# per object and each robot pod serves two (sim 9101, cerebellum 9102).
apiVersion: v1
kind: Service
metadata:
  name: robot-sim-metrics
  labels:
    cerebra.dev/job: sim  # Prometheus job name (components/servicemonitor, docs/scaling.md)
    app.kubernetes.io/name: robot
    cerebra.dev/metrics: sim
  annotations:
    prometheus.io/scrape: "true"
    prometheus.io/port: "9101"
    prometheus.io/path: /metrics
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: robot
  ports:
    - name: metrics-sim
      port: 9101
      targetPort: metrics-sim
---
apiVersion: v1
kind: Service
metadata:
  name: robot-cerebellum-metrics
  labels:
    cerebra.dev/job: cerebellum  # Prometheus job name (components/servicemonitor, docs/scaling.md)
    app.kubernetes.io/name: robot
    cerebra.dev/metrics: cerebellum
  annotations:
    prometheus.io/scrape: "true"
    prometheus.io/port: "9102"
    prometheus.io/path: /metrics
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: robot
  ports:
    - name: metrics-cbl
      port: 9102
      targetPort: metrics-cbl
