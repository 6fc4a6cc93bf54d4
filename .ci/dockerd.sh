#!/usr/bin/env bash
# CI only: make sure a Docker engine answers.
#   .ci/dockerd.sh start  -> prints "DOCKER_HOST started|reused": reuses an engine that answers, or starts
#                            our own dockerd (pidfile, data-root, exec-root, socket under $CI_DOCKER_DIR)
#   .ci/dockerd.sh stop   -> stops the dockerd of $CI_DOCKER_DIR by its pidfile; call it only after "started"
set -euo pipefail
dir=${CI_DOCKER_DIR:-/tmp/cerebra-ci-docker}
sock="$dir/docker.sock"
pidfile="$dir/dockerd.pid"
log() { echo "[.ci/dockerd] $*" >&2; }

answers() { DOCKER_HOST="$1" timeout 10 docker info >/dev/null 2>&1; }

start() {
  if [ -n "${DOCKER_HOST:-}" ] && answers "$DOCKER_HOST"; then echo "$DOCKER_HOST reused"; return; fi
  if answers unix:///var/run/docker.sock; then echo "unix:///var/run/docker.sock reused"; return; fi
  if answers "unix://$sock"; then echo "unix://$sock reused"; return; fi
  if ! command -v dockerd >/dev/null 2>&1; then
    log "installing docker.io (Debian)"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends docker.io >&2
  fi
  mkdir -p "$dir/data" "$dir/exec"
  log "starting dockerd (data-root $dir/data, socket $sock)"
  # Own pidfile/exec-root/data-root/socket so we never touch another engine on this machine.
  nohup dockerd --host "unix://$sock" --pidfile "$pidfile" --data-root "$dir/data" \
    --exec-root "$dir/exec" >"$dir/dockerd.log" 2>&1 &
  for _ in $(seq 1 60); do
    if answers "unix://$sock"; then echo "unix://$sock started"; return; fi
    sleep 1
  done
  log "dockerd did not answer within 60 s; last log lines:"; tail -n 30 "$dir/dockerd.log" >&2
  exit 1
}

stop() {
  [ -f "$pidfile" ] || { log "no dockerd pidfile in $dir: nothing to stop"; return 0; }
  pid=$(cat "$pidfile")
  log "stopping dockerd pid $pid"
  kill "$pid" 2>/dev/null || true
  for _ in $(seq 1 30); do kill -0 "$pid" 2>/dev/null || break; sleep 1; done
  if kill -0 "$pid" 2>/dev/null; then kill -9 "$pid" 2>/dev/null || true; fi
}

case "${1:-start}" in
  start) start ;;
  stop) stop ;;
  *) echo "usage: $0 start|stop" >&2; exit 2 ;;
esac
