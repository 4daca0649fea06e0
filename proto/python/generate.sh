#!/usr/bin/env bash
# Regenerates thermoloco_client/thermoloco_pb2*.py from ../thermoloco.proto with grpcio-tools
# (PYTHON: an interpreter with grpcio-tools==1.86.0). With --check, fails when the committed files
# differ from what the proto generates (make test runs it).
set -euo pipefail
cd "$(dirname "$0")"
python=${PYTHON:-python3}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
"$python" -m grpc_tools.protoc -Ithermoloco_client=.. --python_out="$out" --grpc_python_out="$out" ../thermoloco.proto
for file in thermoloco_pb2.py thermoloco_pb2_grpc.py; do
    if [ "${1:-}" = "--check" ]; then
        cmp -s "$out/thermoloco_client/$file" "thermoloco_client/$file" || {
            echo "proto/python/thermoloco_client/$file is stale: run proto/python/generate.sh" >&2
            exit 1
        }
    else
        cp "$out/thermoloco_client/$file" "thermoloco_client/$file"
    fi
done
