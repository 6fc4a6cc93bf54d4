# The brain's `cloud` backend pointed at an in-cluster vLLM (OpenAI-compatible) on a GPU
# node; the brain itself stays the light CPU image. Create the Secret first:
#   kubectl -n cerebra-vllm create secret generic cerebra-secrets \
#     --from-literal=gateway-token=$(openssl rand -hex 32) \
#     --from-literal=cloud-api-key=$(openssl rand -hex 32) [--from-literal=hf-token=hf_...]
# (cloud-api-key is both vLLM's --api-key and the brain's CLOUD_API_KEY.)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: cerebra-vllm
resources:
  - namespace.yaml
  - ../../base
  - vllm.yaml
components:
  - ../../components/brain-pdb
replicas:
  - name: robot
    count: 4
  # The cloud backend sends one request at a time per replica and waits on vLLM with an idle
  # CPU, so a CPU HPA would never scale it: size it as 0.2 Hz x robots x vLLM latency (s),
  # at least 2 for availability; vLLM batches what the replicas send.
  - name: brain
    count: 2
patches:
  - path: gateway-robots.yaml
  - path: brain-cloud.yaml
