apiVersion: v1
kind: Namespace
metadata:
  name: cerebra-dev
  labels:
    pod-security.kubernetes.io/enforce: restricted
