# Brain on an NVIDIA GPU with the full image (torch + transformers + lerobot).
#   LOCAL_MODEL_DIR=/path/to/Qwen2.5-VL-3B-Instruct docker compose -f docker-compose.yml -f docker-compose.gpu.yml up --build
# or VLA_BACKEND=lerobot LEROBOT_POLICY_PATH=/models/my_policy (a folder under $CEREBRA_MODELS_DIR).
# Needs the NVIDIA Container Toolkit on the host.
services:
  brain:
    image: cerebra/brain-full:${CEREBRA_TAG:-latest}
    build:
      args:
        EXTRAS: model lerobot  # the brain's optional dependencies: torch, transformers, lerobot (+ ffmpeg)
        TORCH_INDEX_URL: ${TORCH_INDEX_URL:-}
    environment:
      VLA_BACKEND: ${VLA_BACKEND:-local-model}
      LOCAL_MODEL_DIR: ${LOCAL_MODEL_DIR_IN_CONTAINER:-/models/vlm}
      LOCAL_DEVICE: cuda
      LEROBOT_POLICY_PATH: ${LEROBOT_POLICY_PATH:-}
      LEROBOT_DEVICE: cuda
      HF_HUB_OFFLINE: ${HF_HUB_OFFLINE:-1}
    volumes:
      - ${CEREBRA_MODELS_DIR:-./models}:/models:ro
    healthcheck:
      start_period: 300s  # loading a model takes a while
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: ${BRAIN_GPU_COUNT:-1}
              capabilities: [gpu]
