#!/usr/bin/env bash
# Makes the local base image (default thermoloco-base:bookworm) that both Dockerfiles start FROM.
# No registry is reachable here, so it is a Debian rootfs made with debootstrap from Debian's
# packages and imported into Docker. Done once per machine; later runs find the tag and return.
set -euo pipefail
tag=${THERMOLOCO_BASE_IMAGE:-thermoloco-base:bookworm}
if docker image inspect "$tag" >/dev/null 2>&1; then
    exit 0
fi
if ! command -v debootstrap >/dev/null; then
    apt-get update -qq && apt-get install -y -qq debootstrap >/dev/null
fi
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
debootstrap --variant=minbase --include=ca-certificates bookworm "$root" http://deb.debian.org/debian >/dev/null
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
tar -C "$root" -c . | docker import - "$tag" >/dev/null
echo "made $tag"
