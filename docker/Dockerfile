# relmo command-line image (the server image will extend this when it lands).
# Build from the repository root:  docker build -f docker/Dockerfile -t relmo .
FROM rust:1-slim-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
COPY config ./config
RUN cargo build --release --locked --bin relmo

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --home-dir /work relmo && mkdir -p /work && chown relmo /work
COPY --from=build /src/target/release/relmo /usr/local/bin/relmo
USER relmo
WORKDIR /work
ENTRYPOINT ["relmo"]
CMD ["--help"]
