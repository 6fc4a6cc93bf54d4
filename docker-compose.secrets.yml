# Secrets as Docker secrets (files) instead of env vars: each file in ./secrets/ is mounted at
# /run/secrets/<name> and the images' entrypoint exports it as <NAME> (gateway_token -> GATEWAY_TOKEN).
#   mkdir -p secrets && printf %s "$(openssl rand -hex 24)" > secrets/gateway_token
#   docker compose -f docker-compose.yml -f docker-compose.secrets.yml up --build
services:
  gateway:
    environment:
      GATEWAY_TOKEN: ""  # empty: taken from the secret
    secrets: [gateway_token]
  alertmanager:  # authenticates to the gateway's alert webhook with the same token
    environment:
      GATEWAY_TOKEN: ""
    secrets: [gateway_token]
  brain:
    environment:
      CLOUD_API_KEY: ""
    secrets: [cloud_api_key]

secrets:
  gateway_token:
    file: ${GATEWAY_TOKEN_FILE:-./secrets/gateway_token}
  cloud_api_key:
    file: ${CLOUD_API_KEY_FILE:-./secrets/cloud_api_key}
