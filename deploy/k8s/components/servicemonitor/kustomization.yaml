# Opt-in for clusters with the Prometheus Operator (kube-prometheus-stack): one ServiceMonitor
# that scrapes every cerebra metrics Service with `job` = sim | cerebellum | brain | gateway,
# the job names deploy/prometheus/ rules and the Grafana dashboard use. Add to an overlay:
#   components: [../../components/servicemonitor]
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
resources:
  - servicemonitor.yaml
