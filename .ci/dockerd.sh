#!/usr/bin/env bash
# CI only: make sure a Docker engine answers. Prints the DOCKER_HOST to use on stdout.
#   .ci/dockerd.sh start  -> reuse a running engine, or start our own dockerd (pidfile, data-root, socket under $CI_DOCKER_DIR)
#   .ci/dockerd.sh stop   -> stop the dockerd we started (by its pidfile), nothing else
set -euo pipefail
dir=${CI_DOCKER_DIR:-/tmp/cerebra-ci-docker}
sock="$dir/docker.sock"
pidfile="$dir/dockerd.pid"
log() { echo "[.ci/dockerd] $*" >&2; }

answers() { DOCKER_HOST="$1" timeout 10 docker info >/dev/null 2>&1; }

start() {
  if [ -n "${DOCKER_HOST:-}" ] && answers "$DOCKER_HOST"; then echo "$DOCKER_HOST"; return; fi
  if answers unix:///var/run/docker.sock; then echo unix:///var/run/docker.sock; return; fi
  if answers "unix://$sock"; then echo "unix://$sock"; return; fi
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
    if answers "unix://$sock"; then touch "$dir/started-by-ci"; echo "unix://$sock"; return; fi
    sleep 1
  done
  log "dockerd did not answer within 60 s; last log lines:"; tail -n 30 "$dir/dockerd.log" >&2
  exit 1
}

stop() {
  [ -f "$dir/started-by-ci" ] && [ -f "$pidfile" ] || { log "no dockerd of ours to stop"; return 0; }
  pid=$(cat "$pidfile")
  log "stopping dockerd pid $pid"
  kill "$pid" 2>/dev/null || true
  for _ in $(seq 1 30); do kill -0 "$pid" 2>/dev/null || break; sleep 1; done
  kill -0 "$pid" 2>/dev/null && kill -9 "$pid" 2>/dev/null || true
  rm -f "$dir/started-by-ci"
}

case "${1:-start}" in
  start) start ;;
  stop) stop ;;
  *) echo "usage: $0 start|stop" >&2; exit 2 ;;
esac
