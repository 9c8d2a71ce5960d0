# flightrisk service image: release binary (service build, no training code) on a slim Debian.
#   docker build -t flightrisk .
#   docker run -p 8080:8080 -e FLIGHTRISK_API_KEYS=change-me \
#     -v /path/to/shared/data:/data:ro -v flightrisk-jobs:/var/lib/flightrisk flightrisk
# Without API keys the server listens on loopback only, so a container needs FLIGHTRISK_API_KEYS
# (or FLIGHTRISK_API_KEYS_FILE) to be reachable. models/ and windfields/ (campus, city) ship
# inside the image; the external CFD map (hawkins) comes from the data volume. Vehicle packages
# (`flightrisk vehicle fit`) in vehicles/ ship with it, or mount a folder of them there.

FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
COPY benches ./benches
COPY examples ./examples
# Compiled in: the flight profile, prediction-error and Liu fits (models/) and the vehicle
# manifests (vehicles/).
COPY models ./models
COPY vehicles ./vehicles
RUN cargo build --release --locked --bin flightrisk

FROM debian:bookworm-slim
# Unpinned on purpose: bookworm-slim's ca-certificates and curl take security updates.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates curl \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /var/lib/flightrisk --create-home flightrisk
WORKDIR /opt/flightrisk
COPY --from=build /src/target/release/flightrisk /usr/local/bin/flightrisk
COPY models ./models
COPY vehicles ./vehicles
COPY windfields ./windfields
USER 10001
ENV FLIGHTRISK_BIND=0.0.0.0:8080 \
    FLIGHTRISK_DB=/var/lib/flightrisk/jobs.sqlite \
    FLIGHTRISK_DATA_DIR=/data \
    FLIGHTRISK_MODEL=/opt/flightrisk/models/s-tcn.json \
    FLIGHTRISK_WINDFIELDS_DIR=/opt/flightrisk/windfields \
    FLIGHTRISK_VEHICLES_DIR=/opt/flightrisk/vehicles
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=3s --start-period=10s \
    CMD ["curl", "-fsS", "http://127.0.0.1:8080/healthz"]
ENTRYPOINT ["flightrisk"]
CMD ["serve"]
