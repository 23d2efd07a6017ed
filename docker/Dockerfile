# HairNet service image: slim, non-root, model inside.
#
#   docker build -f docker/Dockerfile -t hairnet .                      (from the repo root)
#   docker run -p 127.0.0.1:8000:8000 hairnet
#
# Build arguments:
#   BASE      base image with python3 ≥ 3.11 and its venv module (an official Python image
#             by default; .ci/podman-smoke.sh passes a local Debian image)
#   MODEL     model folder to bake in (default models/hairnet-v1, docs/ARCHITECTURE.md)
#   PIP_CERT  CA bundle for pip, for builds behind a TLS-intercepting proxy
ARG BASE=python:3.11-slim

# ---------------------------------------------------------------- dependencies
FROM ${BASE} AS deps
ARG PIP_CERT=
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 PYTHONDONTWRITEBYTECODE=1
RUN python3 -m venv /opt/venv
COPY pyproject.toml /tmp/pyproject.toml
# the runtime dependencies of pyproject.toml only (no dev, no train extras)
RUN /opt/venv/bin/python -c "import tomllib; \
print('\n'.join(tomllib.load(open('/tmp/pyproject.toml', 'rb'))['project']['dependencies']))" \
        > /tmp/requirements.txt \
 && PIP_CERT="${PIP_CERT}" /opt/venv/bin/pip install -r /tmp/requirements.txt \
 && find /opt/venv -name "__pycache__" -prune -exec rm -rf {} +

# the sources and the model, as .dockerignore lets them in; the model folder moves to
# models/hairnet-v1 wherever MODEL points
ARG MODEL=models/hairnet-v1
COPY . /src
# (the files every model folder holds: hairnet/model_folder.py's FILES)
RUN set -e; cd /src; \
    if [ "${MODEL}" != "models/hairnet-v1" ]; then \
        rm -rf models/hairnet-v1; mkdir -p models; mv "${MODEL}" models/hairnet-v1; fi; \
    files=$(/opt/venv/bin/python -c "from hairnet.model_folder import FILES; print(*FILES)"); \
    for f in $files; do \
        test -f "models/hairnet-v1/$f" || { echo "model file ${MODEL}/$f is missing" >&2; \
                                             exit 1; }; done; \
    rm -rf build pyproject.toml; find . -name "__pycache__" -prune -exec rm -rf {} +

# ---------------------------------------------------------------- runtime
FROM ${BASE}
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    MALLOC_ARENA_MAX=2 \
    MALLOC_MMAP_THRESHOLD_=268435456 \
    MALLOC_TRIM_THRESHOLD_=1073741824 \
    HAIRNET_HOST=0.0.0.0 \
    HAIRNET_PORT=8000 \
    HAIRNET_MODEL_DIR=/app/models/hairnet-v1
RUN (getent group hairnet || groupadd --system --gid 10001 hairnet) \
 && (getent passwd hairnet || useradd --system --uid 10001 --gid hairnet --no-create-home \
        --home-dir /app --shell /usr/sbin/nologin hairnet)
COPY --from=deps /opt/venv /opt/venv
COPY --from=deps /src /app
WORKDIR /app
# numba compiles the reconstruction kernel once, here. Its cache must sit in a writable
# folder even to be read, and compose runs the image with a read-only root, so the
# compiled cache is built in /opt and copied to /tmp (a tmpfs there) at each start.
RUN NUMBA_CACHE_DIR=/opt/hairnet-numba \
    python3 -c "from service.reconstruct import fit, refine; refine.warm_up(); fit.warm_up()" \
 && chmod -R a+rX /opt/hairnet-numba
ENV NUMBA_CACHE_DIR=/tmp/hairnet-numba
USER 10001:10001
EXPOSE 8000
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=3s --start-period=60s --retries=3 \
    CMD ["python3", "-c", "import sys, urllib.request as u; sys.exit(0 if u.urlopen('http://127.0.0.1:8000/readyz', timeout=2).status == 200 else 1)"]
CMD ["sh", "-c", "cp -r /opt/hairnet-numba /tmp/ && exec python3 -m service"]
