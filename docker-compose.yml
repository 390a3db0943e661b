# Fleetcast production-like stack: API + Celery workers + Postgres + Redis + MinIO (S3).
#
#   docker compose up -d --build                  # API on http://localhost:8000, CPU worker
#   docker compose --profile gpu up -d --build    # ... plus the GPU worker (NVIDIA hosts)
#   docker compose up -d --scale worker=4         # more CPU workers (or FLEETCAST_WORKER_REPLICAS=4)
#   docker compose run --rm api fleetcast keys create --role admin --areas '*'
#
# Every setting below can be overridden from the shell or a `.env` file next to this file.
# The defaults are for local use only: set POSTGRES_PASSWORD and MINIO_ROOT_PASSWORD (and
# MINIO_ROOT_USER) to real secrets before exposing anything. Passwords are embedded in
# URLs (database, mc alias), so keep them URL-safe ([A-Za-z0-9._~-]).
#
# GPU training: Compose cannot change a service's environment per profile. When you enable
# the `gpu` profile, also set FLEETCAST_TRAIN_QUEUE=gpu in `.env` so the API routes training
# jobs to the `gpu` queue; otherwise it defaults to `cpu` and the GPU worker sits idle.

name: fleetcast

# Settings shared by every Fleetcast container (API, migrations, workers).
x-fleetcast-env: &fleetcast-env
  FLEETCAST_DATABASE_URL: postgresql+psycopg2://${POSTGRES_USER:-fleetcast}:${POSTGRES_PASSWORD:-fleetcast}@postgres:5432/${POSTGRES_DB:-fleetcast}
  FLEETCAST_BROKER_URL: redis://redis:6379/0
  FLEETCAST_RESULT_BACKEND: redis://redis:6379/1
  FLEETCAST_STORAGE_BACKEND: s3
  FLEETCAST_S3_ENDPOINT_URL: http://minio:9000
  # Where clients reach the bucket: presigned part URLs of direct uploads name it (docs/api.md).
  FLEETCAST_S3_PUBLIC_ENDPOINT_URL: ${FLEETCAST_S3_PUBLIC_ENDPOINT_URL:-http://localhost:9000}
  FLEETCAST_S3_BUCKET: ${FLEETCAST_S3_BUCKET:-fleetcast}
  FLEETCAST_S3_REGION: ${FLEETCAST_S3_REGION:-us-east-1}
  FLEETCAST_S3_ACCESS_KEY_ID: ${MINIO_ROOT_USER:-fleetcast}
  FLEETCAST_S3_SECRET_ACCESS_KEY: ${MINIO_ROOT_PASSWORD:-fleetcast-secret}
  # The same credentials under the names boto3 reads on its own.
  AWS_ACCESS_KEY_ID: ${MINIO_ROOT_USER:-fleetcast}
  AWS_SECRET_ACCESS_KEY: ${MINIO_ROOT_PASSWORD:-fleetcast-secret}
  AWS_DEFAULT_REGION: ${FLEETCAST_S3_REGION:-us-east-1}
  # cpu | gpu -- which Celery queue training jobs go to (see the GPU note at the top).
  FLEETCAST_TRAIN_QUEUE: ${FLEETCAST_TRAIN_QUEUE:-cpu}
  # The bundle signing key, one for the API and every worker (docs/bundle-format.md). Create it once
  # with `fleetcast new-signing-key secrets/signing-key.pem`; compose refuses to start without it.
  FLEETCAST_SIGNING_KEY_FILE: /run/secrets/signing_key

# The CPU image, used by migrate, api and worker. Each of them carries the same build so
# any one can be started on its own; BuildKit's cache makes the repeats free.
x-fleetcast-app: &fleetcast-app
  image: ${FLEETCAST_IMAGE:-fleetcast:latest}
  build:
    context: .
    dockerfile: docker/Dockerfile
    args:
      TORCH_INDEX_URL: ${FLEETCAST_TORCH_INDEX_URL:-https://download.pytorch.org/whl/cpu}
  environment: *fleetcast-env
  init: true

# What the long-running Fleetcast services wait for.
x-fleetcast-depends: &fleetcast-depends
  postgres:
    condition: service_healthy
  redis:
    condition: service_healthy
  migrate:
    condition: service_completed_successfully
  minio-init:
    condition: service_completed_successfully

services:
  postgres:
    image: postgres:16
    restart: unless-stopped
    environment:
      POSTGRES_USER: ${POSTGRES_USER:-fleetcast}
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-fleetcast}
      POSTGRES_DB: ${POSTGRES_DB:-fleetcast}
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "${POSTGRES_USER:-fleetcast}", "-d", "${POSTGRES_DB:-fleetcast}"]
      interval: 5s
      timeout: 5s
      retries: 10
      start_period: 10s

  redis:
    image: redis:7
    restart: unless-stopped
    # Queued stage messages survive a Redis restart; without this the reaper re-queues a job whose
    # message was lost only after FLEETCAST_STAGE_PICKUP_TIMEOUT_S.
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10

  minio:
    image: minio/minio
    restart: unless-stopped
    command: ["server", "/data", "--console-address", ":9001"]
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:-fleetcast}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:-fleetcast-secret}
    volumes:
      - minio-data:/data
    ports:
      # S3 API and web console, reachable from this host only.
      - "127.0.0.1:${MINIO_API_PORT:-9000}:9000"
      - "127.0.0.1:${MINIO_CONSOLE_PORT:-9001}:9001"
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 5s
      timeout: 5s
      retries: 10
      start_period: 5s

  # One-shot: create the bucket (idempotent).
  minio-init:
    image: minio/mc
    restart: "no"
    depends_on:
      minio:
        condition: service_healthy
    environment:
      MC_HOST_fleetcast: http://${MINIO_ROOT_USER:-fleetcast}:${MINIO_ROOT_PASSWORD:-fleetcast-secret}@minio:9000
    command: ["mb", "--ignore-existing", "fleetcast/${FLEETCAST_S3_BUCKET:-fleetcast}"]

  # One-shot: Alembic migrations to head.
  migrate:
    <<: *fleetcast-app
    restart: "no"
    command: ["fleetcast", "migrate"]
    depends_on:
      postgres:
        condition: service_healthy

  api:
    <<: *fleetcast-app
    restart: unless-stopped
    command: ["fleetcast", "serve", "--no-worker", "--host", "0.0.0.0", "--port", "8000", "--api-processes", "2"]
    secrets: [signing_key]
    ports:
      - "${FLEETCAST_API_PORT:-8000}:8000"
    depends_on: *fleetcast-depends
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 20s

  worker:
    <<: *fleetcast-app
    restart: unless-stopped
    command: ["fleetcast", "worker", "--queues", "cpu"]
    secrets: [signing_key]
    depends_on: *fleetcast-depends
    # Celery finishes the task in hand on SIGTERM; give it a moment before SIGKILL.
    stop_grace_period: 60s
    deploy:
      replicas: ${FLEETCAST_WORKER_REPLICAS:-1}

  # GPU worker: only with `--profile gpu`, on a host with the NVIDIA Container Toolkit.
  # Remember FLEETCAST_TRAIN_QUEUE=gpu in .env (see the top of this file).
  worker-gpu:
    <<: *fleetcast-app
    profiles: [gpu]
    image: ${FLEETCAST_GPU_IMAGE:-fleetcast-gpu:latest}
    build:
      context: .
      dockerfile: docker/Dockerfile.gpu
      args:
        TORCH_INDEX_URL: ${FLEETCAST_GPU_TORCH_INDEX_URL:-https://download.pytorch.org/whl/cu126}
    restart: unless-stopped
    command: ["fleetcast", "worker", "--queues", "gpu"]
    secrets: [signing_key]
    depends_on: *fleetcast-depends
    stop_grace_period: 60s
    deploy:
      replicas: ${FLEETCAST_GPU_WORKER_REPLICAS:-1}
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: all
              capabilities: [gpu]

secrets:
  signing_key:
    file: ${FLEETCAST_SIGNING_KEY_SECRET:-./secrets/signing-key.pem}

volumes:
  postgres-data:
  redis-data:
  minio-data:
