#!/bin/sh
# Entrypoint of the alertmanager container: the gateway's write token into the credentials file that
# alertmanager.yml names, then Alertmanager itself (the official image's /bin/alertmanager, or Debian's
# prometheus-alertmanager in the CI image) with the arguments given.
set -eu
token_file=/alertmanager/gateway_token
umask 077
if [ -s /run/secrets/gateway_token ]; then
  cat /run/secrets/gateway_token > "$token_file"
else
  printf '%s' "${GATEWAY_TOKEN:-}" > "$token_file"
fi
unset GATEWAY_TOKEN
for exe in alertmanager prometheus-alertmanager; do
  if command -v "$exe" >/dev/null 2>&1; then exec "$exe" "$@"; fi
done
echo "start.sh: no alertmanager binary found" >&2
exit 1
