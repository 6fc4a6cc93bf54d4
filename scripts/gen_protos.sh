#!/usr/bin/env bash
# Regenerate the Python gRPC code from protos/ into the shared package.
# Usage: scripts/gen_protos.sh [--check]   (--check: fail if the committed code is stale)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
py=${PYTHON:-$root/.venv/bin/python}
out=$root/services/common/src
if [ "${1:-}" = "--check" ]; then
  tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
  mkdir -p "$tmp/cerebra/v1"
  "$py" -m grpc_tools.protoc -I "$root/protos" --python_out="$tmp" --pyi_out="$tmp" --grpc_python_out="$tmp" \
    "$root"/protos/cerebra/v1/*.proto
  for f in "$tmp"/cerebra/v1/*; do
    rel=${f#"$tmp"/}
    if ! cmp -s "$f" "$out/$rel"; then
      echo "generated code is stale: $rel (run 'make protos')" >&2; exit 1
    fi
  done
  echo "generated code is up to date"
  exit 0
fi
"$py" -m grpc_tools.protoc -I "$root/protos" --python_out="$out" --pyi_out="$out" --grpc_python_out="$out" \
  "$root"/protos/cerebra/v1/*.proto
echo "generated $(ls "$out"/cerebra/v1/*_pb2*.py* | wc -l) files into services/common/src/cerebra/v1"
