apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: brain
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: brain
  minReplicas: 1
  maxReplicas: 4
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300  # model brains load slowly: do not flap
