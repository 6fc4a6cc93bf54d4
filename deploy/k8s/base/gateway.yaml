# The only entry point from outside the namespace (see networkpolicy.yaml).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: gateway
  labels:
    app.kubernetes.io/name: gateway
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: gateway
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gateway
        cerebra.dev/role: gateway
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      automountServiceAccountToken: false
      enableServiceLinks: false
      terminationGracePeriodSeconds: 10
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: gateway
          image: cerebra/gateway:latest
          imagePullPolicy: IfNotPresent
          env:
            - name: GATEWAY_HOST
              value: 0.0.0.0
            - name: GATEWAY_PORT
              value: "8080"
            # ID=CEREBELLUM|SIM per robot; ids are the StatefulSet's pod names. Keep it in step
            # with the robot replicas (overlays/fleet/gateway-robots.yaml; checked by tests/k8s).
            - name: GATEWAY_ROBOTS
              value: robot-0=robot-0.robot:50052|robot-0.robot:50051
            - name: GATEWAY_TOKEN
              valueFrom:
                secretKeyRef:
                  name: cerebra-secrets
                  key: gateway-token
            - name: HOME
              value: /tmp
          ports:
            - name: http
              containerPort: 8080
          livenessProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 5
            timeoutSeconds: 2
          resources:
            requests:
              cpu: 100m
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
apiVersion: v1
kind: Service
metadata:
  name: gateway
  labels:
    cerebra.dev/job: gateway  # Prometheus job name (components/servicemonitor, docs/scaling.md)
    app.kubernetes.io/name: gateway
spec:
  type: ClusterIP  # expose with an Ingress / LoadBalancer of your cluster; overlays may change the type
  selector:
    app.kubernetes.io/name: gateway
  ports:
    - name: http
      port: 8080
      targetPort: http
