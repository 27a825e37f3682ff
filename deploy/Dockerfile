# cotrack: every binary (cotrack, cotrack-agent, cotrack-target-sim, cotrack-attacker) in one
# slim image, run as a non-root user.
#
# With internet (the ordinary way):
#   docker build -f deploy/Dockerfile -t cotrack:latest .
# Offline (no registry): make a base image with deploy/base-image.sh, build the binaries on the
# host, and build the `prebuilt` target from a context holding only them:
#   deploy/build-image.sh            (does all of it)
#
# Stage order matters for the classic builder, which builds every stage before the target:
# the offline `prebuilt` target comes before the stage that needs a Rust image.

ARG BASE_IMAGE=debian:bookworm-slim
ARG BUILDER_IMAGE=rust:1-bookworm

FROM ${BASE_IMAGE} AS runtime-base
# No useradd in a minbase system: write the account directly.
RUN echo 'cotrack:x:10001:10001:cotrack:/home/cotrack:/usr/sbin/nologin' >> /etc/passwd \
 && echo 'cotrack:x:10001:' >> /etc/group \
 && mkdir -p /home/cotrack /etc/cotrack /var/lib/cotrack \
 && chown 10001:10001 /home/cotrack /var/lib/cotrack
WORKDIR /home/cotrack
ENV COTRACK_LOG=info

# Offline: the context is a directory with bin/ holding the host-built binaries.
FROM runtime-base AS prebuilt
COPY bin/ /usr/local/bin/
USER 10001:10001
ENTRYPOINT ["/usr/local/bin/cotrack"]

FROM ${BUILDER_IMAGE} AS build
WORKDIR /src
COPY . .
RUN cargo build --release --workspace --locked \
 && mkdir /out \
 && cp target/release/cotrack target/release/cotrack-agent target/release/cotrack-target-sim target/release/cotrack-attacker /out/

FROM runtime-base AS runtime
COPY --from=build /out/ /usr/local/bin/
USER 10001:10001
ENTRYPOINT ["/usr/local/bin/cotrack"]
