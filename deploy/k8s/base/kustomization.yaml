# cerebra on Kubernetes: one robot (sim + cerebellum pod), the brain, the gateway.
# Images are the ones docker compose builds (cerebra/<service>:latest); retag them in an
# overlay's `images:` for your registry. Render: kubectl kustomize deploy/k8s/overlays/<dev|fleet|vllm>; apply: kubectl apply -k ...
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: cerebra
    includeSelectors: false
resources:
  - robot.yaml
  - brain.yaml
  - gateway.yaml
  - networkpolicy.yaml
# The Grafana dashboard for a Grafana that loads labelled ConfigMaps (the grafana helm
# chart's dashboard sidecar). The files are copies of deploy/grafana/ (kustomize may not
# read outside this folder); scripts: deploy/k8s/sync-grafana.sh, checked by tests/k8s.
configMapGenerator:
  - name: cerebra-grafana-dashboards
    files:
      - grafana/cerebra.json
    options:
      disableNameSuffixHash: true
      labels:
        grafana_dashboard: "1"
      annotations:
        grafana_folder: cerebra
