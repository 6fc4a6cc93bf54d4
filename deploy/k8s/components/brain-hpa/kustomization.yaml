# Brain replicas follow CPU (every backend's request handling burns CPU; a GPU backend
# also burns CPU per request for image decode + tokenisation). For latency-based scaling
# see docs/scaling.md (needs prometheus-adapter for the Pods metric).
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
resources:
  - hpa.yaml
  - pdb.yaml
