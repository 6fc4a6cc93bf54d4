# Node drains take brain replicas down one at a time. While a brain is away the cerebellums
# drive on their local fallback, so a single replica may still be evicted.
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
resources:
  - pdb.yaml
