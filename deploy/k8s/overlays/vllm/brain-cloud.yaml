apiVersion: apps/v1
kind: Deployment
metadata:
  name: brain
spec:
  template:
    spec:
      containers:
        - name: brain
          env:
            - name: VLA_BACKEND
              value: cloud
            - name: CLOUD_BASE_URL
              value: http://vllm:8000/v1
            - name: CLOUD_MODEL
              value: Qwen/Qwen2.5-VL-3B-Instruct  # = vLLM's --served-model-name
            - name: CLOUD_TIMEOUT_S
              value: "30"
---
# The brain may call vLLM (and nothing else but DNS).
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: brain
spec:
  policyTypes: ["Ingress", "Egress"]
  egress:
    - to:
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: vllm
      ports:
        - protocol: TCP
          port: 8000
