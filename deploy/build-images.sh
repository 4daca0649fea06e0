#!/usr/bin/env bash
# Builds the learner and actor images from binaries built on this host (no toolchain in the images).
# The learner image carries only the libraries of the torch wheel that `ldd` shows the `thermoloco`
# binary loading: without `--features cuda` libtorch_cuda is not linked, but the cu130 wheel's
# libtorch_cpu itself needs libcudart and libcupti (profiler), so those two come along (see README for
# the CUDA variant). The actor and evaluator images hold one binary each and no libtorch.
# The binaries are built with replays (feature `replay`), as `make test-slow` builds them: the
# cluster's evaluator can record them, and the cluster suites after the slow suites rebuild nothing
# (a build without the feature would also leave featureless binaries under target/release for the
# next `cargo test -p thermoloco-tests`, whose replay suite then fails).
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/base-image.sh
cargo build --release --bins --features thermoloco-learner/replay
stage=target/docker
rm -rf "$stage"
mkdir -p "$stage/learner/lib" "$stage/actor" "$stage/evaluator"
strip -o "$stage/learner/thermoloco" target/release/thermoloco
strip -o "$stage/actor/thermoloco-actor" target/release/thermoloco-actor
strip -o "$stage/evaluator/thermoloco-evaluator" target/release/thermoloco-evaluator
torch_site=$(readlink -f .libtorch/..)
ldd target/release/thermoloco | awk '$2 == "=>" && $3 ~ /^\// { print $3 }' | while read -r library; do
    case "$(readlink -f "$library")" in
        "$torch_site"/*) cp -L "$library" "$stage/learner/lib/" ;;
    esac
done
if [ -z "$(ls "$stage/learner/lib")" ]; then
    echo "no libtorch library found in ldd's output for target/release/thermoloco" >&2
    exit 1
fi
tag=${THERMOLOCO_IMAGE_TAG:-dev}
docker build -q -t "thermoloco-learner:$tag" -f deploy/Dockerfile.learner "$stage/learner" >/dev/null
docker build -q -t "thermoloco-actor:$tag" -f deploy/Dockerfile.actor "$stage/actor" >/dev/null
docker build -q -t "thermoloco-evaluator:$tag" -f deploy/Dockerfile.evaluator "$stage/evaluator" >/dev/null
echo "built thermoloco-learner:$tag ($(du -sh "$stage/learner" | cut -f1)), thermoloco-actor:$tag ($(du -sh "$stage/actor" | cut -f1)) and thermoloco-evaluator:$tag ($(du -sh "$stage/evaluator" | cut -f1))"
