# Per-robot requests from `cerebra bench fleet` (docs/scaling.md).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: robot
spec:
  template:
    spec:
      topologySpreadConstraints:
        - maxSkew: 2
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: robot
