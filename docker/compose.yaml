# Two caltag replicas on one PostgreSQL, behind an eclipse/zenoh router.
# From the repository root: docker compose -f docker/compose.yaml up --build
# HTTP: replica 1 on 127.0.0.1:8081, replica 2 on 127.0.0.1:8082 (any replica serves any
# session). Zenoh: vehicles and stations connect to the router on 7447; both replicas are its
# clients and split the stations by leases in PostgreSQL (a dead replica's stations are taken
# over within CALTAG_ZENOH_LEASE_TTL_S, 3 s by default).

name: caltag

services:
  postgres:
    image: postgres:16-bookworm
    environment:
      POSTGRES_USER: caltag
      POSTGRES_PASSWORD: caltag
      POSTGRES_DB: caltag
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U caltag -d caltag"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  zenoh-router:
    image: eclipse/zenoh:1.10.2
    command: ["--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "7447:7447"
    restart: unless-stopped

  caltag-1:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: caltag:latest
    environment:
      CALTAG_DATABASE_URL: postgres://caltag:caltag@postgres:5432/caltag
      # The compose network is private and the HTTP ports are published on loopback only;
      # configure station tokens (a mounted config file) before exposing them further.
      CALTAG_INSECURE: "true"
      CALTAG_ZENOH_MODE: client
      CALTAG_ZENOH_CONNECT: tcp/zenoh-router:7447
    volumes:
      - caltag1:/var/lib/caltag
    ports:
      - "127.0.0.1:8081:8080"
    depends_on:
      postgres:
        condition: service_healthy
      zenoh-router:
        condition: service_started
    restart: unless-stopped

  caltag-2:
    image: caltag:latest
    environment:
      CALTAG_DATABASE_URL: postgres://caltag:caltag@postgres:5432/caltag
      CALTAG_INSECURE: "true"
      CALTAG_ZENOH_MODE: client
      CALTAG_ZENOH_CONNECT: tcp/zenoh-router:7447
    volumes:
      - caltag2:/var/lib/caltag
    ports:
      - "127.0.0.1:8082:8080"
    depends_on:
      postgres:
        condition: service_healthy
      zenoh-router:
        condition: service_started
    restart: unless-stopped

volumes:
  pgdata:
  caltag1:
  caltag2:
