# Agent workers only, for a second (third, …) machine: they join the team whose router runs
# on the hub machine (deploy/compose.yaml publishes it on port 7447).
#   MAPF_HUB=tcp/<hub-host>:7447 docker compose -f deploy/compose.agents.yaml \
#     --env-file deploy/.env.example up --scale agent_worker=4
# Same image, same MAPF_RUN / MAPF_TEAM / MAPF_PRESET / MAPF_PRESET_OVERRIDES as the hub.
#
# Profile `router`: a router on this machine that connects to the hub, and agent workers
# that go through it (one link to the hub for all of them; θ⁻ crosses it once):
#   MAPF_HUB=tcp/<hub-host>:7447 docker compose -f deploy/compose.agents.yaml \
#     --profile router up router agent_worker_routed --scale agent_worker_routed=4
# Validated with `docker-compose config` (scripts/compose_check.sh, tests/deploy).

x-mapf-build: &mapf-build
  context: ..
  dockerfile: deploy/Dockerfile
  args:
    TORCH_VERSION: ${TORCH_VERSION:-2.13.0}
    TORCH_INDEX_URL: ${TORCH_INDEX_URL:-https://download.pytorch.org/whl/cpu}

# What deploy/compose.yaml gives its agent workers, less the endpoint (see there).
x-mapf-agent-env: &mapf-agent-env
  MAPF_RUN: ${MAPF_RUN:-default}
  MAPF_TEAM: ${MAPF_TEAM:-0}
  MAPF_PRESET: ${MAPF_PRESET:-small}
  MAPF_PRESET_OVERRIDES:
  MAPF_COMMIT_ON:
  MAPF_METRICS_INTERVAL_S: ${MAPF_METRICS_INTERVAL_S:-5}
  MAPF_MAX_MESSAGE_BYTES: ${MAPF_MAX_MESSAGE_BYTES:-67108864}
  MAPF_LOG_LEVEL: ${MAPF_LOG_LEVEL:-INFO}
  MAPF_ZENOH__MODE: client
  MAPF_ZENOH__MULTICAST_SCOUTING: "false"
  MAPF_ZENOH__CONFIG_FILE:
  # No hub within this many seconds: exit 3, and compose restarts the worker (on-failure).
  MAPF_ZENOH__CONNECT_TIMEOUT_S: ${MAPF_ZENOH__CONNECT_TIMEOUT_S:-30}
  MAPF_ZENOH__RETRY_INITIAL_S: ${MAPF_ZENOH__RETRY_INITIAL_S:-0.1}
  MAPF_ZENOH__RETRY_MAX_S: ${MAPF_ZENOH__RETRY_MAX_S:-2}
  # No MAPF_SERVICE_ID, no MAPF_SEED: each replica is <hostname>-<pid>, with its own rng.
  MAPF_SLOTS:
  MAPF_DEVICE: ${MAPF_DEVICE:-cpu}
  MAPF_TORCH_THREADS: ${MAPF_TORCH_THREADS:-1}
  MAPF_TARGET_WAIT_S: ${MAPF_TARGET_WAIT_S:-5}
  MAPF_SAMPLE_TIMEOUT_S: ${MAPF_SAMPLE_TIMEOUT_S:-2}
  MAPF_NOT_YET_BACKOFF_S: ${MAPF_NOT_YET_BACKOFF_S:-0.2}
  MAPF_OBS_QUEUE: ${MAPF_OBS_QUEUE:-256}

x-mapf-agent: &mapf-agent
  build: *mapf-build
  image: ${DQN_IMAGE:-mapf-dqn:latest}
  init: true
  restart: on-failure
  command: ["python", "-m", "services.agent_worker"]

services:
  # Clients of the hub router, directly. No container_name: `--scale agent_worker=N` works.
  agent_worker:
    <<: *mapf-agent
    environment:
      <<: *mapf-agent-env
      MAPF_ZENOH__CONNECT: ${MAPF_HUB:?set MAPF_HUB=tcp/<hub-host>:7447}

  # --profile router: a local router, connected to the hub (router to router, gossip on).
  router:
    profiles: ["router"]
    image: eclipse/zenoh:1.10.2  # the eclipse-zenoh Python package's version
    command: ["-c", "/etc/zenoh/router.json5", "--rest-http-port", "8000",
              "-e", "${MAPF_HUB:?set MAPF_HUB=tcp/<hub-host>:7447}"]
    volumes:
      - ./zenoh/router.json5:/etc/zenoh/router.json5:ro
    # Nothing published: only this machine's agent workers use it (over the compose network).
    healthcheck:
      test: ["CMD", "wget", "-qO-", "http://127.0.0.1:8000/@/local/router"]
      interval: 5s
      timeout: 3s
      retries: 12
      start_period: 5s
    restart: unless-stopped

  # --profile router: agent workers that reach the hub through the local router.
  agent_worker_routed:
    <<: *mapf-agent
    profiles: ["router"]
    environment:
      <<: *mapf-agent-env
      MAPF_ZENOH__CONNECT: tcp/router:7447
    depends_on:
      router:
        condition: service_healthy
