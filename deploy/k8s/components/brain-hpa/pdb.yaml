apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: brain
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: brain
