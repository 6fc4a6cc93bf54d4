apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: brain
spec:
  maxUnavailable: 1  # never more than one brain down for a drain; with one replica the drain proceeds (robots fall back safely)
  selector:
    matchLabels:
      app.kubernetes.io/name: brain
