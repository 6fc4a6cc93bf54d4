# Brain replicas follow CPU: right for backends that compute in the brain pod (rule, and
# local-model / lerobot, whose pods are busy while the GPU works). Not for `cloud` / `ollama`,
# which wait on another server with an idle CPU (see overlays/vllm). For latency-based
# scaling see docs/scaling.md (needs prometheus-adapter for the Pods metric).
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
resources:
  - hpa.yaml
