#!/usr/bin/env bash
# Copy the Grafana dashboards from deploy/grafana/ into the kustomize base (kustomize may
# not read files outside a kustomization's folder). tests/k8s fails when the copies drift.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
src="$here/../grafana/dashboards"
dst="$here/base/grafana"
mkdir -p "$dst"
rm -f "$dst"/*.json
cp "$src"/*.json "$dst"/
ls "$dst"
