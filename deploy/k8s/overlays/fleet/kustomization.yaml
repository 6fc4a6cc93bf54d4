# N robots (StatefulSet replicas; keep the gateway's robot list in step, see below) and a
# model brain on GPU nodes, scaled by an HPA. Create the Secret first (docs/scaling.md):
#   kubectl -n cerebra create secret generic cerebra-secrets \
#     --from-literal=gateway-token=$(openssl rand -hex 32) [--from-literal=hf-token=...]
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: cerebra
resources:
  - namespace.yaml
  - ../../base
  - models-pvc.yaml
components:
  - ../../components/brain-hpa
  - ../../components/brain-pdb
replicas:
  - name: robot
    count: 8
patches:
  - path: gateway-robots.yaml
  - path: brain-gpu.yaml
  - path: robot-spread.yaml
images:
  - name: cerebra/brain
    newName: cerebra/brain-full  # the variant with torch + transformers + lerobot (./Dockerfile with EXTRAS="model lerobot", see docker-compose.gpu.yml)
