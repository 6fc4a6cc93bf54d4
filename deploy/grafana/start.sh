#!/bin/sh
# Entrypoint of the grafana container: Grafana's admin password from $GF_SECURITY_ADMIN_PASSWORD (compose:
# GRAFANA_ADMIN_PASSWORD) or the Docker secret /run/secrets/grafana_admin_password; without one (or with the
# well-known "admin") Grafana is not started. Then the official image's /run.sh.
set -eu
if [ -s /run/secrets/grafana_admin_password ]; then
  export GF_SECURITY_ADMIN_PASSWORD__FILE=/run/secrets/grafana_admin_password
  unset GF_SECURITY_ADMIN_PASSWORD
elif [ -z "${GF_SECURITY_ADMIN_PASSWORD:-}" ] || [ "${GF_SECURITY_ADMIN_PASSWORD}" = "admin" ]; then
  echo "grafana: no admin password: set GRAFANA_ADMIN_PASSWORD or the grafana_admin_password secret" \
       "(docker-compose.secrets.yml); not starting with admin/admin" >&2
  exit 2
fi
exec /run.sh "$@"
