# One more team of a multi-team run: its replay, its averager and its agent workers, joining
# the hub that deploy/compose.yaml runs (the router, the env worker, the recorder and team 0).
# Every service of the run, the hub's too, gets the same MAPF_PRESET_OVERRIDES with
# {"teams": N}; each extra team is its own compose project with MAPF_TEAM=1 … N-1:
#   MAPF_PRESET_OVERRIDES='{"teams": 2}' docker compose -f deploy/compose.yaml up
#   MAPF_PRESET_OVERRIDES='{"teams": 2}' MAPF_TEAM=1 MAPF_HUB=tcp/<hub-host>:7447 \
#     docker compose -p mapf-team1 -f deploy/compose.team.yaml up --scale agent_worker=2
# The env worker drives each team's bodies by that team's agent workers only; each team's
# transitions go to its own replay and its θ⁻ comes from its own averager (docs/deploy.md).
# Validated with `docker-compose config` (scripts/compose_check.sh, tests/deploy).

x-mapf-build: &mapf-build
  context: ..
  dockerfile: deploy/Dockerfile
  args:
    TORCH_VERSION: ${TORCH_VERSION:-2.13.0}
    TORCH_INDEX_URL: ${TORCH_INDEX_URL:-https://download.pytorch.org/whl/cpu}

# What deploy/compose.yaml gives its services, with the hub as the endpoint.
x-mapf-env: &mapf-env
  MAPF_RUN: ${MAPF_RUN:-default}
  MAPF_TEAM: ${MAPF_TEAM:?set MAPF_TEAM to this team (1 … teams-1)}
  MAPF_PRESET: ${MAPF_PRESET:-small}
  MAPF_PRESET_OVERRIDES:
  MAPF_COMMIT_ON:
  MAPF_METRICS_INTERVAL_S: ${MAPF_METRICS_INTERVAL_S:-5}
  MAPF_MAX_MESSAGE_BYTES: ${MAPF_MAX_MESSAGE_BYTES:-67108864}
  MAPF_LOG_LEVEL: ${MAPF_LOG_LEVEL:-INFO}
  MAPF_ZENOH__MODE: client
  MAPF_ZENOH__CONNECT: ${MAPF_HUB:?set MAPF_HUB=tcp/<hub-host>:7447}
  MAPF_ZENOH__MULTICAST_SCOUTING: "false"
  MAPF_ZENOH__CONFIG_FILE:
  MAPF_ZENOH__CONNECT_TIMEOUT_S: ${MAPF_ZENOH__CONNECT_TIMEOUT_S:-30}
  MAPF_ZENOH__RETRY_INITIAL_S: ${MAPF_ZENOH__RETRY_INITIAL_S:-0.1}
  MAPF_ZENOH__RETRY_MAX_S: ${MAPF_ZENOH__RETRY_MAX_S:-2}

x-mapf-service: &mapf-service
  build: *mapf-build
  image: ${DQN_IMAGE:-mapf-dqn:latest}
  init: true
  restart: on-failure

services:
  replay:
    <<: *mapf-service
    command: ["python", "-m", "services.replay"]
    environment:
      <<: *mapf-env
      MAPF_SERVICE_ID: replay-${MAPF_TEAM}
      MAPF_CAPACITY:
      MAPF_MIN_SIZE:
      MAPF_SAMPLES_PER_INSERT:
      MAPF_ERROR_BUFFER:
      MAPF_MAX_SAMPLE: ${MAPF_MAX_SAMPLE:-262144}
      MAPF_INSERT_QUEUE: ${MAPF_INSERT_QUEUE:-4096}
      MAPF_CHECKPOINT_DIR: /data/checkpoints
      MAPF_CHECKPOINT_EVERY_S: ${MAPF_CHECKPOINT_EVERY_S:-60}
    volumes:
      - checkpoints:/data/checkpoints
    stop_grace_period: 30s

  target_averager:
    <<: *mapf-service
    command: ["python", "-m", "services.target_averager"]
    environment:
      <<: *mapf-env
      MAPF_SERVICE_ID: target_averager-${MAPF_TEAM}
      MAPF_ROUND_DEADLINE_S: ${MAPF_ROUND_DEADLINE_S:-5}
      MAPF_WEIGHTS_QUEUE: ${MAPF_WEIGHTS_QUEUE:-64}
      MAPF_TORCH_THREADS: ${MAPF_TORCH_THREADS:-1}
      MAPF_STATE_DIR: /data/state
    volumes:
      - state:/data/state

  agent_worker:
    # No MAPF_SERVICE_ID: each replica is <hostname>-<pid> (`--scale agent_worker=N`).
    <<: *mapf-service
    command: ["python", "-m", "services.agent_worker"]
    environment:
      <<: *mapf-env
      MAPF_SLOTS:
      MAPF_DEVICE: ${MAPF_DEVICE:-cpu}
      MAPF_TORCH_THREADS: ${MAPF_TORCH_THREADS:-1}
      MAPF_TARGET_WAIT_S: ${MAPF_TARGET_WAIT_S:-5}
      MAPF_SAMPLE_TIMEOUT_S: ${MAPF_SAMPLE_TIMEOUT_S:-2}
      MAPF_NOT_YET_BACKOFF_S: ${MAPF_NOT_YET_BACKOFF_S:-0.2}
      MAPF_OBS_QUEUE: ${MAPF_OBS_QUEUE:-256}

volumes:
  checkpoints:
  state:
