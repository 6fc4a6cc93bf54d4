# One robot, rule brain, a throw-away gateway token. For a laptop cluster (kind, k3d, minikube):
#   kubectl apply -k deploy/k8s/overlays/dev
#   kubectl -n cerebra-dev port-forward svc/gateway 8080:8080
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: cerebra-dev
resources:
  - namespace.yaml
  - ../../base
secretGenerator:
  - name: cerebra-secrets
    literals:
      - gateway-token=dev-token  # dev only; fleet/vllm read a Secret you create (docs/scaling.md)
