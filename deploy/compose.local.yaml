# Override of compose.yaml for hosts with no image registry (no Docker Hub, no PyTorch index):
#   docker compose -f deploy/compose.yaml -f deploy/compose.local.yaml up
# - the image builds on a local base image (PYTHON_IMAGE, e.g. one made with mmdebstrap and
#   `docker import`), with the torch wheel and CA bundle of deploy/local/ and the host's network
#   (pip reaches PyPI the way the host does): deploy/Dockerfile, scripts/compose_e2e.sh;
# - the router is the project's own (`mapf router`, a router-mode zenoh session of the
#   eclipse-zenoh package, the same version) instead of the eclipse/zenoh image. compose.yaml
#   keeps the pinned official router.

x-local-build: &local-build
  context: ..
  dockerfile: deploy/Dockerfile
  network: host
  args:
    PYTHON_IMAGE: ${PYTHON_IMAGE:-mapf-base:bookworm}
    TORCH_WHEEL: ${TORCH_WHEEL:-}
    BUILD_CA: ${BUILD_CA:-}

services:
  router:
    image: ${DQN_IMAGE:-mapf-dqn:latest}
    build: *local-build
    init: true
    command: ["mapf", "router", "--config", "/etc/zenoh/router.json5",
              "--listen", "tcp/0.0.0.0:7447"]
    environment:
      ZENOH_RUNTIME: "(rx: (worker_threads: 8))"
    # The image has no wget or curl: healthy once the router accepts TCP connections.
    healthcheck:
      test: ["CMD", "python", "-c",
             "import socket; socket.create_connection(('127.0.0.1', 7447), 2).close()"]
      interval: 2s
      timeout: 3s
      retries: 30
      start_period: 2s

  replay:
    build: *local-build
  target_averager:
    build: *local-build
  env_worker:
    build: *local-build
  agent_worker:
    build: *local-build
  recorder:
    build: *local-build
  view:
    build: *local-build
