# syntax=docker/dockerfile:1
# Sheepdog images. Build from the repository root:
#   docker build -f docker/Dockerfile --target service  -t sheepdog-service  .
#   docker build -f docker/Dockerfile --target executor -t sheepdog-executor .
# (docker/compose.yaml does both.) Not built in CI: the project's machines run no Docker engine.

FROM python:3.11-slim AS base
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin sheepdog
WORKDIR /app
# Dependencies first (cached while only the sources change): metadata, then the tree.
COPY pyproject.toml README.md ./
COPY planner ./planner
COPY twin ./twin
COPY urdf ./urdf
COPY service ./service
COPY clients ./clients
COPY sheepdog ./sheepdog

# --- the planning service -------------------------------------------------------------------
FROM base AS service
# Editable install: the twin finds urdf/ next to its package (twin/assets.py).
RUN pip install -e ".[service,twin]"
USER sheepdog
# A non-loopback bind needs SHEEPDOG_API_KEY (the service refuses to start without it).
ENV SHEEPDOG_HOST=0.0.0.0 \
    SHEEPDOG_PORT=8000 \
    SHEEPDOG_EVALUATIONS_DB=/home/sheepdog/evaluations.sqlite
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=3s --start-period=40s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request as u; r = u.urlopen('http://127.0.0.1:8000/healthz', timeout=2); sys.exit(0 if r.status == 200 else 1)"]
CMD ["sheepdog", "serve"]

# --- the robot-side executor ----------------------------------------------------------------
FROM base AS executor
RUN pip install -e ".[robot,service,twin]"
USER sheepdog
# Mount the cell config at /etc/sheepdog/cell.toml. Dry run unless --live is given.
CMD ["sheepdog", "robot", "--config", "/etc/sheepdog/cell.toml"]
