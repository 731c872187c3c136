# lgrhp: the interactive planner (`lgrhp serve`) with the shipped terrains and oracles.
#
#   docker build -t lgrhp .
#   docker run --rm -p 8080:8080 -e LGRHP_TOKEN=choose-a-long-token -v lgrhp-data:/data lgrhp
#   open http://localhost:8080/?token=choose-a-long-token
#
# The server binds 0.0.0.0 inside the container, so it refuses to start without a token
# (LGRHP_TOKEN or --token). The SQLite database lives in the /data volume.

# ---- build ----
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p lgrhp-cli \
    && cp target/release/lgrhp /usr/local/bin/lgrhp

# ---- run ----
FROM debian:bookworm-slim
RUN groupadd --system --gid 10001 lgrhp \
    && useradd --system --uid 10001 --gid 10001 --create-home --home-dir /app lgrhp \
    && mkdir -p /data && chown lgrhp /data
COPY --from=build /usr/local/bin/lgrhp /usr/local/bin/lgrhp
COPY --from=build /src/oracles /app/oracles
COPY --from=build /src/terrains /app/terrains
ENV LGRHP_ORACLE_DIR=/app/oracles/default
USER lgrhp
WORKDIR /app
VOLUME /data
EXPOSE 8080
CMD ["lgrhp", "serve", "--addr", "0.0.0.0:8080", "--db", "/data/lgrhp.sqlite"]
