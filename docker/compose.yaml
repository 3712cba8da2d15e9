# The service with PostgreSQL and a Ray head + one worker.
#   COMET_HIL_API_TOKEN=... docker compose -f docker/compose.yaml up --build
# Campaigns with `executor: {name: ray}` run on the Ray nodes; executors and their addresses
# are the service's settings (docker/service.yaml), never a client's.
name: comet-hil
services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: comet
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
      POSTGRES_DB: comet_hil
    volumes: [pgdata:/var/lib/postgresql/data]
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "comet", "-d", "comet_hil"]
      interval: 5s
      retries: 10

  ray-head:
    build: {context: .., dockerfile: docker/Dockerfile}
    command: ["ray", "start", "--head", "--port=6379", "--ray-client-server-port=10001",
              "--dashboard-host=0.0.0.0", "--block"]
    shm_size: 2gb
    volumes: [runs:/data]

  ray-worker:
    build: {context: .., dockerfile: docker/Dockerfile}
    command: ["ray", "start", "--address=ray-head:6379", "--block"]
    depends_on: [ray-head]
    shm_size: 2gb
    volumes: [runs:/data]

  service:
    build: {context: .., dockerfile: docker/Dockerfile}
    environment:
      COMET_HIL_ENVIRONMENT: production
      COMET_HIL_API_TOKEN: ${COMET_HIL_API_TOKEN:?set COMET_HIL_API_TOKEN}
      COMET_HIL_DATABASE_URL: postgresql+psycopg://comet:${POSTGRES_PASSWORD}@postgres:5432/comet_hil
      COMET_HIL_BENCHES: ${COMET_HIL_BENCHES:-}
      COMET_HIL_CONFIG: /app/docker/service.yaml
      COMET_HIL_DATA_DIR: /data
    ports: ["127.0.0.1:8000:8000"]  # loopback only: put a TLS proxy in front (README, Security)
    depends_on:
      postgres: {condition: service_healthy}
      ray-head: {condition: service_started}
    volumes: [runs:/data, ./service.yaml:/app/docker/service.yaml:ro]

volumes:
  pgdata:
  runs:
