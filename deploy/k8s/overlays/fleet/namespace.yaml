apiVersion: v1
kind: Namespace
metadata:
  name: cerebra
  labels:
    pod-security.kubernetes.io/enforce: restricted
