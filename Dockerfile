# syntax=docker/dockerfile:1
# ionet inference service: `docker build -t ionet:0.1.0 .` then
# `docker run --rm -p 8000:8000 ionet:0.1.0` (or deploy/docker-compose.yml, deploy/k8s/).
# Runtime dependencies only: the train extra (torch, onnx) is not installed.

ARG PYTHON_VERSION=3.11

FROM python:${PYTHON_VERSION}-slim AS build
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
WORKDIR /src
# Dependencies first, from the project metadata alone, so that code edits reuse this layer.
COPY pyproject.toml README.md ./
RUN python -c "import tomllib; print('\\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" \
    > /tmp/requirements.txt
RUN pip install --upgrade pip \
    && pip install -r /tmp/requirements.txt
COPY service ./service
COPY clients ./clients
RUN pip install --no-deps . \
    && python -c "import ionet.api, ionet.core.registry" \
    && ionet serve --help >/dev/null

FROM python:${PYTHON_VERSION}-slim
ARG UID=10001
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    MPLCONFIGDIR=/tmp/matplotlib \
    IONET_HOST=0.0.0.0 \
    IONET_PORT=8000 \
    IONET_MODELS=/app/models
RUN groupadd --system --gid ${UID} ionet \
    && useradd --system --uid ${UID} --gid ionet --home-dir /app --no-create-home \
       --shell /usr/sbin/nologin ionet
WORKDIR /app
COPY --from=build /opt/venv /opt/venv
# Models are read-only data: owned by root, readable by the service user.
COPY models ./models
USER ${UID}:${UID}
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/healthz' % os.environ.get('IONET_PORT', '8000'), timeout=2)"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["ionet"]
# Every setting comes from the IONET_* environment (docs/operations.md); none is fixed here.
CMD ["serve"]
