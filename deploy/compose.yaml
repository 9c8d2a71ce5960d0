# flightrisk behind a reverse proxy: PostgreSQL, three replicas sharing it, nginx in front.
#   cd deploy && printf 'change-me\n' > api-keys.txt && POSTGRES_PASSWORD=... docker compose up --build
# Then http://localhost:8080 (keys in api-keys.txt, one per line). The replicas claim jobs and
# sweep chunks from PostgreSQL under leases, so any replica answers for any job; one that dies
# loses nothing (its work is taken over when its lease runs out, FLIGHTRISK_LEASE_S).
# Validated in CI with `docker-compose config` (docker-compose 1.29).
version: "3.8"

x-flightrisk: &flightrisk
  build:
    context: ..
  image: flightrisk:latest
  restart: unless-stopped
  depends_on:
    - postgres
  environment:
    FLIGHTRISK_DB: postgres://flightrisk:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/flightrisk
    FLIGHTRISK_API_KEYS_FILE: /run/secrets/api_keys
    FLIGHTRISK_JOB_WORKERS: "1"
    FLIGHTRISK_DB_POOL_SIZE: "8"
  secrets:
    - api_keys
  volumes:
    # The external data (the hawkins CFD map); optional.
    - ${FLIGHTRISK_DATA:-./data}:/data:ro

services:
  postgres:
    image: postgres:15
    restart: unless-stopped
    environment:
      POSTGRES_USER: flightrisk
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
      POSTGRES_DB: flightrisk
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "flightrisk"]
      interval: 5s
      timeout: 3s
      retries: 10

  flightrisk-1: *flightrisk
  flightrisk-2: *flightrisk
  flightrisk-3: *flightrisk

  proxy:
    image: nginx:1.27
    restart: unless-stopped
    depends_on:
      - flightrisk-1
      - flightrisk-2
      - flightrisk-3
    ports:
      - "8080:8080"
    volumes:
      - ./nginx.conf:/etc/nginx/nginx.conf:ro

secrets:
  api_keys:
    file: ./api-keys.txt

volumes:
  postgres-data:
