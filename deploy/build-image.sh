#!/usr/bin/env bash
# Builds the cotrack image offline: the base from deploy/base-image.sh, the binaries from the
# host's release build, the Dockerfile's `prebuilt` target.
#   deploy/build-image.sh [IMAGE]     (default cotrack:local)
set -euo pipefail
cd "$(dirname "$0")/.."
image=${1:-cotrack:local}
base=${BASE_IMAGE:-cotrack-base:bookworm}
deploy/base-image.sh "$base"
bins=(cotrack cotrack-agent cotrack-target-sim cotrack-attacker)
for b in "${bins[@]}"; do
  [ -x "target/release/$b" ] || { echo "target/release/$b missing: cargo build --release --workspace first" >&2; exit 1; }
done
context=$(mktemp -d /tmp/cotrack-image.XXXXXX)
trap 'rm -rf "$context"' EXIT
mkdir "$context/bin"
for b in "${bins[@]}"; do cp "target/release/$b" "$context/bin/"; done
# The release profile keeps debug info for profiling; the image does not need it (465 -> ~150 MB).
if command -v strip >/dev/null; then strip --strip-debug "$context"/bin/*; fi
previous=$(docker image inspect --format '{{.Id}}' "$image" 2>/dev/null || true)
docker build --quiet -f deploy/Dockerfile --target prebuilt --build-arg BASE_IMAGE="$base" --label project=cotrack -t "$image" "$context"
# The image this tag named before, if nothing else uses it (it carries our label).
current=$(docker image inspect --format '{{.Id}}' "$image")
if [ -n "$previous" ] && [ "$previous" != "$current" ]; then docker image rm "$previous" >/dev/null 2>&1 || true; fi
echo "$image built on $base"
