# Spread robot pods over nodes (losing a node loses few robots); requests/limits are in the base.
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
