# syntax=docker/dockerfile:1
#
# Fleetcast CPU image: API, migrations, CPU Celery worker, CLI.
#
#   docker build -f docker/Dockerfile -t fleetcast .
#   docker run --rm -p 8000:8000 fleetcast                       # API only
#   docker run --rm fleetcast fleetcast worker --queues cpu
#
# Build args:
#   PYTHON_IMAGE      base image for both stages            (python:3.11-slim)
#   TORCH_INDEX_URL   extra pip index consulted for torch;    (PyTorch CPU wheels)
#                     keeps pip from pulling the multi-GB CUDA build. Empty = PyPI only.
#   FLEETCAST_EXTRAS  comma-separated pyproject extras to install, e.g. "dev"  (none)
#
# The GPU worker image is docker/Dockerfile.gpu; keep the two in step.

ARG PYTHON_IMAGE=python:3.11-slim

# ---------------------------------------------------------------------------
# builder: resolve and install everything into a self-contained venv
# ---------------------------------------------------------------------------
FROM ${PYTHON_IMAGE} AS builder

ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ARG FLEETCAST_EXTRAS=

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH

RUN python -m venv "$VIRTUAL_ENV" \
 && pip install --no-cache-dir --upgrade pip

WORKDIR /src

# 1) Dependencies only (cached until pyproject.toml or the build args change).
COPY pyproject.toml ./
COPY docker/pyproject_requirements.py /tmp/pyproject_requirements.py
RUN python /tmp/pyproject_requirements.py pyproject.toml "$FLEETCAST_EXTRAS" > /tmp/requirements.txt \
 && pip install --no-cache-dir \
        ${TORCH_INDEX_URL:+--extra-index-url "$TORCH_INDEX_URL"} \
        -r /tmp/requirements.txt

# 2) The package itself (a regular, non-editable install: the source tree is not
#    needed at runtime, package data such as alembic.ini / *.mako / *.json ships in it).
#    pip's precompiled .pyc files are kept on purpose: /opt/venv is read-only to the
#    runtime user, so without them every process would recompile on each start.
COPY api ./api
COPY core ./core
COPY storage ./storage
COPY workers ./workers
RUN pip install --no-cache-dir \
        ${TORCH_INDEX_URL:+--extra-index-url "$TORCH_INDEX_URL"} \
        ".${FLEETCAST_EXTRAS:+[$FLEETCAST_EXTRAS]}" \
 && pip check \
 && fleetcast --help > /dev/null \
 && rm -f /tmp/requirements.txt /tmp/pyproject_requirements.py

# ---------------------------------------------------------------------------
# runtime: slim base + the venv, running as an unprivileged user
# ---------------------------------------------------------------------------
FROM ${PYTHON_IMAGE} AS runtime

ARG FLEETCAST_UID=10001
ARG FLEETCAST_GID=10001

ENV VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    HOME=/app \
    FLEETCAST_STORAGE_DIR=/var/lib/fleetcast

# All native libraries the wheels need beyond glibc/libstdc++/zlib are bundled in
# the wheels themselves (opencv-python-headless, shapely, pyproj, psycopg2-binary),
# so no apt packages are installed here.
RUN groupadd --system --gid "$FLEETCAST_GID" fleetcast \
 && useradd --system --uid "$FLEETCAST_UID" --gid fleetcast \
        --home-dir /app --no-create-home --shell /usr/sbin/nologin fleetcast \
 && mkdir -p /app "$FLEETCAST_STORAGE_DIR" \
 && chown fleetcast:fleetcast /app "$FLEETCAST_STORAGE_DIR"

COPY --from=builder /opt/venv /opt/venv
COPY --chmod=0755 docker/entrypoint.sh /usr/local/bin/fleetcast-entrypoint

WORKDIR /app
USER fleetcast:fleetcast

EXPOSE 8000

ENTRYPOINT ["fleetcast-entrypoint"]
# The API only. Drop --no-worker to also run an embedded worker in the same container.
CMD ["fleetcast", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-worker"]
