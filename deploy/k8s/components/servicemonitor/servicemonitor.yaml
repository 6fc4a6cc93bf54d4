apiVersion: monitoring.coreos.com/v1
kind: ServiceMonitor
metadata:
  name: cerebra
  labels:
    release: kube-prometheus-stack  # the chart's default serviceMonitorSelector; change to your release
spec:
  jobLabel: cerebra.dev/job
  selector:
    matchExpressions:
      - key: cerebra.dev/job
        operator: In
        values: ["sim", "cerebellum", "brain", "gateway"]
  endpoints:
    - port: metrics-sim
      path: /metrics
      interval: 5s
    - port: metrics-cbl
      path: /metrics
      interval: 5s
    - port: http
      path: /metrics
      interval: 5s
