# The brain is stateless (one HTTP request per decision), so it scales as a Deployment
# behind one Service; every cerebellum reaches it as http://brain:8000.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: brain
  labels:
    app.kubernetes.io/name: brain
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: brain
  template:
    metadata:
      labels:
        app.kubernetes.io/name: brain
        cerebra.dev/role: brain
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8000"
        prometheus.io/path: /metrics
    spec:
      automountServiceAccountToken: false
      enableServiceLinks: false
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: brain
          image: cerebra/brain:latest
          imagePullPolicy: IfNotPresent
          env:
            - name: BRAIN_HOST
              value: 0.0.0.0
            - name: BRAIN_PORT
              value: "8000"
            - name: VLA_BACKEND
              value: rule
            - name: CLOUD_API_KEY
              valueFrom:
                secretKeyRef:
                  name: cerebra-secrets
                  key: cloud-api-key
                  optional: true
            - name: HF_TOKEN
              valueFrom:
                secretKeyRef:
                  name: cerebra-secrets
                  key: hf-token
                  optional: true
            - name: HF_HOME
              value: /cache/huggingface
            - name: HF_HUB_OFFLINE
              value: "1"  # models come from LOCAL_MODEL_DIR / a volume, never downloaded at request time
            - name: MPLCONFIGDIR
              value: /tmp/matplotlib
            - name: XDG_CACHE_HOME
              value: /cache
            - name: HOME
              value: /tmp
          ports:
            - name: http
              containerPort: 8000
          startupProbe:  # a model backend may take minutes to load; liveness waits for it
            httpGet:
              path: /health
              port: http
            periodSeconds: 5
            failureThreshold: 60
          livenessProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
            - name: cache
              mountPath: /cache
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 256Mi
        - name: cache
          emptyDir:
            sizeLimit: 1Gi
---
apiVersion: v1
kind: Service
metadata:
  name: brain
  labels:
    cerebra.dev/job: brain  # Prometheus job name (components/servicemonitor, docs/scaling.md)
    app.kubernetes.io/name: brain
spec:
  selector:
    app.kubernetes.io/name: brain
  ports:
    - name: http
      port: 8000
      targetPort: http
