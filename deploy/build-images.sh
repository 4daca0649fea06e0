#!/usr/bin/env bash
# Builds the learner and actor images from binaries built on this host (no toolchain in the images).
# The learner image carries only the libtorch libraries the `thermoloco` binary links (CPU: without
# `--features cuda` libtorch_cuda is not linked; see README for the CUDA variant); the actor image
# holds one static-ish binary and no libtorch.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/base-image.sh
cargo build --release --bins
stage=target/docker
rm -rf "$stage"
mkdir -p "$stage/learner/lib" "$stage/actor"
strip -o "$stage/learner/thermoloco" target/release/thermoloco
strip -o "$stage/actor/thermoloco-actor" target/release/thermoloco-actor
torch_lib=$(readlink -f .libtorch)/lib
ldd target/release/thermoloco | awk -v dir="$torch_lib" 'index($3, dir) == 1 { print $3 }' | while read -r library; do
    cp -L "$library" "$stage/learner/lib/"
done
tag=${THERMOLOCO_IMAGE_TAG:-dev}
docker build -q -t "thermoloco-learner:$tag" -f deploy/Dockerfile.learner "$stage/learner" >/dev/null
docker build -q -t "thermoloco-actor:$tag" -f deploy/Dockerfile.actor "$stage/actor" >/dev/null
echo "built thermoloco-learner:$tag ($(du -sh "$stage/learner" | cut -f1)) and thermoloco-actor:$tag ($(du -sh "$stage/actor" | cut -f1))"
