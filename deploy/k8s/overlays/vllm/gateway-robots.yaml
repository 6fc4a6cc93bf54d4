# The gateway's robot list: one entry per StatefulSet pod robot-0 .. robot-3
# (keep it in step with `replicas` in kustomization.yaml; tests/k8s checks it).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: gateway
spec:
  template:
    spec:
      containers:
        - name: gateway
          env:
            - name: GATEWAY_ROBOTS
              value: >-
                robot-0=robot-0.robot:50052|robot-0.robot:50051,robot-1=robot-1.robot:50052|robot-1.robot:50051,robot-2=robot-2.robot:50052|robot-2.robot:50051,robot-3=robot-3.robot:50052|robot-3.robot:50051
