# syntax=docker/dockerfile:1
# One image for every MAPF-DQN service: `python -m services.<name>` (compose's `command:`), and
# the `mapf` and `zenoh` commands. Build from the repository root (compose: context `..`):
#   docker build -f deploy/Dockerfile -t mapf-dqn .
# CPU torch by default. A CUDA build takes torch from another PyTorch index, e.g.
#   docker build -f deploy/Dockerfile -t mapf-dqn:cuda \
#     --build-arg TORCH_INDEX_URL=https://download.pytorch.org/whl/cu128 .
# (the CUDA wheels bring their own CUDA runtime; the host needs the NVIDIA container toolkit).
#
# Without registry access (no Docker Hub, no PyTorch index; scripts/compose_e2e.sh does this):
# a Debian base image made with mmdebstrap (PYTHON_IMAGE), the torch wheel and the host's CA
# bundle dropped into deploy/local/ (TORCH_WHEEL, BUILD_CA: file names there), and
# `--network host` so that pip reaches PyPI the way the host does. deploy/compose.local.yaml
# passes all of them.

ARG PYTHON_IMAGE=python:3.11-slim

# ---- build: a virtualenv with torch, then the project (non-editable) ----------------------
FROM ${PYTHON_IMAGE} AS build
ARG TORCH_VERSION=2.13.0
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ARG TORCH_WHEEL=
ARG BUILD_CA=
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH
# python3, not python: Debian's own python3 package has no `python` command.
RUN python3 -m venv /opt/venv
# Only the build stage sees deploy/local/ (a wheel, a CA bundle); the runtime stage copies the
# virtualenv alone.
COPY deploy/local/ /local/
# torch first, from its own index or the local wheel: the project's `torch>=2.13` is then
# already satisfied, so the project install below never pulls a CUDA build (and its ~3 GB of
# nvidia-* wheels). torch's own dependencies come from PyPI either way.
RUN set -eu; \
    if [ -n "${BUILD_CA}" ]; then export PIP_CERT="/local/${BUILD_CA}"; fi; \
    if [ -n "${TORCH_WHEEL}" ]; then \
      pip install "/local/${TORCH_WHEEL}"; \
    else \
      pip install --index-url "${TORCH_INDEX_URL}" "torch==${TORCH_VERSION}"; \
    fi; \
    python -c "import torch; assert torch.__version__.split('+')[0] == '${TORCH_VERSION}', torch.__version__"
WORKDIR /src
COPY pyproject.toml README.md ./
COPY mapf/ mapf/
COPY services/ services/
RUN set -eu; \
    if [ -n "${BUILD_CA}" ]; then export PIP_CERT="/local/${BUILD_CA}"; fi; \
    pip install ".[view]" ; \
    python -c "import torch, zenoh, mapf.cli, services.common; print('torch', torch.__version__)"

# ---- runtime: the virtualenv only, no source tree, a non-root user -------------------------
FROM ${PYTHON_IMAGE} AS runtime
ENV VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    MPLBACKEND=Agg
# /data/checkpoints, /data/runs and /data/state are where compose mounts the replay's, the
# recorder's and the averager's named volumes (MAPF_CHECKPOINT_DIR, MAPF_RUN_DIR,
# MAPF_STATE_DIR): an empty named volume takes the
# directory's owner, so the non-root user can write to it. Before the virtualenv: a source
# change then rebuilds only the last layer.
RUN groupadd --system --gid 10001 mapf \
 && useradd --system --uid 10001 --gid mapf --create-home --home-dir /home/mapf mapf \
 && mkdir -p /data/checkpoints /data/runs /data/state \
 && chown -R mapf:mapf /data
COPY --from=build /opt/venv /opt/venv
USER mapf
WORKDIR /home/mapf
# No ENTRYPOINT: compose's `command: ["python", "-m", "services.<name>"]` runs as given.
CMD ["mapf", "--help"]
