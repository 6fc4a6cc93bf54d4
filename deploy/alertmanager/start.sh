#!/bin/sh
# Entrypoint of the alertmanager container: the gateway webhook's credential into the credentials file that
# alertmanager.yml names, then Alertmanager itself (the official image's /bin/alertmanager, or Debian's
# prometheus-alertmanager in the CI image) with the arguments given.
set -eu
token_file=/alertmanager/gateway_token
umask 077
shared=/run/cerebra-alerts/token   # written by the gateway when no credential is given
if [ -s /run/secrets/gateway_alerts_token ]; then
  cat /run/secrets/gateway_alerts_token > "$token_file"
elif [ -n "${GATEWAY_ALERTS_TOKEN:-}" ]; then
  printf '%s' "$GATEWAY_ALERTS_TOKEN" > "$token_file"
elif [ -s "$shared" ]; then
  cat "$shared" > "$token_file"
else
  echo "start.sh: no webhook credential (GATEWAY_ALERTS_TOKEN, the gateway_alerts_token secret or $shared)" >&2
  exit 1
fi
unset GATEWAY_ALERTS_TOKEN
for exe in alertmanager prometheus-alertmanager; do
  if command -v "$exe" >/dev/null 2>&1; then exec "$exe" "$@"; fi
done
echo "start.sh: no alertmanager binary found" >&2
exit 1
