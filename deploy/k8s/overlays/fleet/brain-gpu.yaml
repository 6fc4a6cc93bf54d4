# The model brain: a local Hugging Face VLM on one GPU per replica.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: brain
spec:
  template:
    spec:
      nodeSelector:
        nvidia.com/gpu.present: "true"  # label set by NVIDIA GPU feature discovery / the GPU operator
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: brain
          env:
            - name: VLA_BACKEND
              value: local-model
            - name: LOCAL_MODEL_DIR
              value: /models/Qwen2.5-VL-3B-Instruct
            - name: LOCAL_DEVICE
              value: cuda
          # CPU request 1: a saturated model brain keeps about one core busy (one request at a time,
          # the host thread waits on the GPU), so the HPA's 70 % target means "mostly busy".
          resources:
            requests:
              cpu: "1"
              memory: 12Gi
              nvidia.com/gpu: "1"
            limits:
              cpu: "4"
              memory: 24Gi
              nvidia.com/gpu: "1"
          volumeMounts:
            - name: models
              mountPath: /models
              readOnly: true
            - name: dshm
              mountPath: /dev/shm
      volumes:
        - name: models
          persistentVolumeClaim:
            claimName: brain-models
            readOnly: true
        - name: dshm
          emptyDir:
            medium: Memory
            sizeLimit: 2Gi
