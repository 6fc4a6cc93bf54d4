# Brain on a model server instead of the rule backend.
# Ollama on the host:
#   VLA_BACKEND=ollama docker compose -f docker-compose.yml -f docker-compose.llm.yml up --build
# Any OpenAI-compatible server (OpenAI, vLLM, SGLang, ...):
#   VLA_BACKEND=cloud CLOUD_BASE_URL=http://vllm:8000/v1 CLOUD_MODEL=Qwen/Qwen2.5-VL-7B-Instruct \
#   CLOUD_API_KEY=... docker compose -f docker-compose.yml -f docker-compose.llm.yml up --build
# (or keep the key out of env: add -f docker-compose.secrets.yml and put it in ./secrets/cloud_api_key).
services:
  brain:
    environment:
      VLA_BACKEND: ${VLA_BACKEND:-ollama}
      OLLAMA_URL: ${OLLAMA_URL:-http://host.docker.internal:11434}
      OLLAMA_MODEL: ${OLLAMA_MODEL:-qwen2.5vl}
      OLLAMA_TIMEOUT_S: ${OLLAMA_TIMEOUT_S:-20}
      CLOUD_BASE_URL: ${CLOUD_BASE_URL:-}
      CLOUD_MODEL: ${CLOUD_MODEL:-}
      CLOUD_API_KEY: ${CLOUD_API_KEY:-}
      CLOUD_TIMEOUT_S: ${CLOUD_TIMEOUT_S:-30}
    extra_hosts:
      - host.docker.internal:host-gateway
