# relmo server image. Build from the repository root:
#   docker build -f docker/Dockerfile -t relmo .
# Run (data in a named volume, API on port 8080):
#   docker run -p 8080:8080 -v relmo-data:/data relmo
FROM rust:1-slim-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
COPY config ./config
COPY assets ./assets
COPY ui ./ui
RUN cargo build --release --locked --bin relmo

FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends curl ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /data relmo \
 && mkdir -p /data && chown relmo /data
COPY --from=build /src/target/release/relmo /usr/local/bin/relmo
USER relmo
WORKDIR /data
VOLUME ["/data"]
EXPOSE 8080
ENV RELMO__SERVER__ADDR=0.0.0.0:8080 \
    RELMO__STORE__DATA_DIR=/data \
    RELMO__LOG__FORMAT=json
HEALTHCHECK --interval=30s --timeout=3s --start-period=10s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/readyz || exit 1
# SIGTERM (docker stop) drains requests and flushes the store.
STOPSIGNAL SIGTERM
ENTRYPOINT ["relmo"]
CMD ["serve"]
