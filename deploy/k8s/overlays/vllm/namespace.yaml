apiVersion: v1
kind: Namespace
metadata:
  name: cerebra-vllm
  labels:
    pod-security.kubernetes.io/enforce: restricted
