# Model weights for the brain, filled once (e.g. a Job running `huggingface-cli download`,
# or copied in); ReadOnlyMany so every brain replica on every GPU node mounts the same files.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: brain-models
spec:
  accessModes: ["ReadOnlyMany"]
  resources:
    requests:
      storage: 40Gi
