# Secrets as Docker secrets (files) instead of env vars: each file in ./secrets/ is mounted at
# /run/secrets/<name> and the images' entrypoint exports it as <NAME> (gateway_token -> GATEWAY_TOKEN).
#   mkdir -p secrets && printf %s "$(openssl rand -hex 24)" > secrets/gateway_token
#   printf %s "$(openssl rand -hex 16)" > secrets/grafana_admin_password
#   docker compose -f docker-compose.yml -f docker-compose.secrets.yml up --build
# Alertmanager authenticates to the gateway's alert webhook with the webhook's own credential (the one the
# gateway generates in the shared volume unless GATEWAY_ALERTS_TOKEN is set), never the gateway token.
services:
  gateway:
    environment:
      GATEWAY_TOKEN: ""  # empty: taken from the secret
    secrets: [gateway_token]
  brain:
    environment:
      CLOUD_API_KEY: ""
    secrets: [cloud_api_key]
  grafana:  # deploy/grafana/start.sh hands the secret to Grafana (GF_SECURITY_ADMIN_PASSWORD__FILE)
    environment:
      GF_SECURITY_ADMIN_PASSWORD: ""
    secrets: [grafana_admin_password]

secrets:
  gateway_token:
    file: ${GATEWAY_TOKEN_FILE:-./secrets/gateway_token}
  cloud_api_key:
    file: ${CLOUD_API_KEY_FILE:-./secrets/cloud_api_key}
  grafana_admin_password:
    file: ${GRAFANA_ADMIN_PASSWORD_FILE:-./secrets/grafana_admin_password}
