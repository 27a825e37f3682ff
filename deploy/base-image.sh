#!/usr/bin/env bash
# Makes a local Debian bookworm base image without any registry: debootstrap --variant=minbase
# from the Debian package mirror apt already uses, then docker import.
#   deploy/base-image.sh [IMAGE]      (default cotrack-base:bookworm)
# Needs root and debootstrap (apt-get install debootstrap); labels the image project=cotrack.
set -euo pipefail
image=${1:-cotrack-base:bookworm}
if docker image inspect "$image" >/dev/null 2>&1; then
  echo "$image exists"
  exit 0
fi
command -v debootstrap >/dev/null || { apt-get update -qq && apt-get install -y -qq debootstrap; }
# The Debian mirror (DEBIAN_MIRROR to use another one, e.g. a local mirror).
mirror=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
root=$(mktemp -d /tmp/cotrack-rootfs.XXXXXX)
trap 'rm -rf "$root"' EXIT
debootstrap --variant=minbase bookworm "$root" "$mirror"
# Smaller and reproducible: no apt caches or logs in the image.
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/* "$root"/var/log/*
tar -C "$root" -c . | docker import --change 'LABEL project=cotrack' --change 'CMD ["/bin/bash"]' - "$image"
echo "$image built from $mirror"
