# The caltag service: built in the official Rust image, run as a non-root user in slim Debian.
# Build from the repository root: docker build -f docker/Dockerfile -t caltag .

FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
# Cargo resolves every declared target, so the manifest comes with src/ and benches/; the
# migrations and the report font are compiled in.
COPY Cargo.toml Cargo.lock ./
COPY src ./src
COPY benches ./benches
COPY migrations ./migrations
COPY assets ./assets
RUN cargo build --release --locked --bin caltag

FROM debian:bookworm-slim
# curl answers the HEALTHCHECK; ca-certificates for TLS to a managed PostgreSQL.
# Versions follow the pinned base image's bookworm point release.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates curl \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 caltag \
    && useradd --system --uid 10001 --gid 10001 --home-dir /var/lib/caltag --create-home caltag
COPY --from=build /src/target/release/caltag /usr/local/bin/caltag
USER 10001:10001
WORKDIR /var/lib/caltag
# Config by environment (README, "Service (HTTP)"): HTTP and Zenoh listen on every interface
# inside the container (the service's loopback defaults would be unreachable through a
# published port); the embedded store under the volume unless CALTAG_DATABASE_URL names
# PostgreSQL. Zenoh has no tokens: publish 7447 only to the vehicles' network.
ENV CALTAG_LISTEN=0.0.0.0:8080 \
    CALTAG_ZENOH_LISTEN=tcp/0.0.0.0:7447 \
    CALTAG_DATA=/var/lib/caltag/data \
    CALTAG_LOG_FORMAT=json
VOLUME ["/var/lib/caltag"]
EXPOSE 8080 7447
HEALTHCHECK --interval=10s --timeout=3s --start-period=10s --retries=3 \
    CMD ["curl", "-fsS", "http://127.0.0.1:8080/readyz"]
ENTRYPOINT ["caltag", "serve"]
