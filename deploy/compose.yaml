# One team on one host: the zenoh router, the four services and the recorder, all configured by MAPF_*
# variables (docs/services.md lists every one; deploy/.env.example documents these).
#   docker compose -f deploy/compose.yaml --env-file deploy/.env.example up --scale agent_worker=3
# Agent workers on other machines join with deploy/compose.agents.yaml (MAPF_HUB=tcp/<this-host>:7447).
# Several teams: MAPF_PRESET_OVERRIDES='{"teams": N}' everywhere; this file runs team 0 and the
# env worker, deploy/compose.team.yaml each further team (docs/deploy.md, "Several teams").
# Validated with `docker-compose config` (scripts/compose_check.sh, tests/deploy).
#
# `${VAR:-default}` takes the shell's or the --env-file's value, else the default, which is
# the service's own default. A variable listed with no value (`MAPF_CAPACITY:`) is passed
# through only when set: those settings have no fixed default (the preset decides) and an
# empty value would be rejected (exit 2).

x-mapf-build: &mapf-build
  context: ..
  dockerfile: deploy/Dockerfile
  args:
    TORCH_VERSION: ${TORCH_VERSION:-2.13.0}
    # CUDA: TORCH_INDEX_URL=https://download.pytorch.org/whl/cu128 (and MAPF_DEVICE=cuda)
    TORCH_INDEX_URL: ${TORCH_INDEX_URL:-https://download.pytorch.org/whl/cpu}

# Settings every service shares (mapf/wire/settings.py ServiceSettings, ZenohSettings).
x-mapf-env: &mapf-env
  MAPF_RUN: ${MAPF_RUN:-default}
  MAPF_TEAM: ${MAPF_TEAM:-0}
  # Every service of a run must get the same preset and overrides.
  MAPF_PRESET: ${MAPF_PRESET:-small}
  MAPF_PRESET_OVERRIDES:
  MAPF_COMMIT_ON:
  MAPF_METRICS_INTERVAL_S: ${MAPF_METRICS_INTERVAL_S:-5}
  MAPF_MAX_MESSAGE_BYTES: ${MAPF_MAX_MESSAGE_BYTES:-67108864}
  MAPF_LOG_LEVEL: ${MAPF_LOG_LEVEL:-INFO}
  MAPF_ZENOH__MODE: ${MAPF_ZENOH__MODE:-client}
  MAPF_ZENOH__CONNECT: ${MAPF_ZENOH__CONNECT:-tcp/router:7447}
  # Docker does not carry multicast: endpoints are always explicit.
  MAPF_ZENOH__MULTICAST_SCOUTING: "false"
  # A client json5 (TLS, user/password) mounted into the containers: README, "A secure router".
  MAPF_ZENOH__CONFIG_FILE:
  MAPF_ZENOH__CONNECT_TIMEOUT_S: ${MAPF_ZENOH__CONNECT_TIMEOUT_S:-30}
  MAPF_ZENOH__RETRY_INITIAL_S: ${MAPF_ZENOH__RETRY_INITIAL_S:-0.1}
  MAPF_ZENOH__RETRY_MAX_S: ${MAPF_ZENOH__RETRY_MAX_S:-2}

x-mapf-service: &mapf-service
  build: *mapf-build
  image: ${DQN_IMAGE:-mapf-dqn:latest}
  init: true
  restart: on-failure
  depends_on:
    router:
      condition: service_healthy

services:
  router:
    # Must be the version of the eclipse-zenoh Python package (pyproject.toml pins 1.10.2).
    image: eclipse/zenoh:1.10.2
    # The image's entrypoint runs zenohd with these arguments. REST (for the healthcheck and
    # `curl localhost:8000/@/local/router`) is off unless --rest-http-port is given.
    command: ["-c", "/etc/zenoh/router.json5", "--rest-http-port", "8000"]
    environment:
      # 8 rx threads, not 2: closing a session on a dead link blocks one ~10 s, and a host
      # whose link is cut takes several sessions with it (mapf/wire/session.py ROUTER_RUNTIME).
      ZENOH_RUNTIME: "(rx: (worker_threads: 8))"
    volumes:
      - ./zenoh/router.json5:/etc/zenoh/router.json5:ro
    ports:
      # The hub (services here, agent workers of other machines) and REST / admin space
      # (this host only); ROUTER_PORT / ROUTER_REST_PORT move them on the host.
      - "${ROUTER_PORT:-7447}:7447"
      - "127.0.0.1:${ROUTER_REST_PORT:-8000}:8000"
    healthcheck:
      # Alpine + busybox: no curl.
      test: ["CMD", "wget", "-qO-", "http://127.0.0.1:8000/@/local/router"]
      interval: 5s
      timeout: 3s
      retries: 12
      start_period: 5s
    restart: unless-stopped

  replay:
    <<: *mapf-service
    command: ["python", "-m", "services.replay"]
    environment:
      <<: *mapf-env
      # One replay per team: a fixed id keeps its metrics key stable across restarts.
      MAPF_SERVICE_ID: replay-${MAPF_TEAM:-0}
      MAPF_CAPACITY:
      MAPF_MIN_SIZE:
      MAPF_SAMPLES_PER_INSERT:
      MAPF_ERROR_BUFFER:
      MAPF_MAX_SAMPLE: ${MAPF_MAX_SAMPLE:-262144}
      MAPF_INSERT_QUEUE: ${MAPF_INSERT_QUEUE:-4096}
      # Where the `checkpoints` volume is mounted (below): restored from on every start.
      MAPF_CHECKPOINT_DIR: /data/checkpoints
      MAPF_CHECKPOINT_EVERY_S: ${MAPF_CHECKPOINT_EVERY_S:-60}
    volumes:
      - checkpoints:/data/checkpoints
    # A clean stop checkpoints first (about 1 s for a 1 M table).
    stop_grace_period: 30s

  target_averager:
    <<: *mapf-service
    command: ["python", "-m", "services.target_averager"]
    environment:
      <<: *mapf-env
      MAPF_SERVICE_ID: target_averager-${MAPF_TEAM:-0}
      MAPF_ROUND_DEADLINE_S: ${MAPF_ROUND_DEADLINE_S:-5}
      MAPF_WEIGHTS_QUEUE: ${MAPF_WEIGHTS_QUEUE:-64}
      MAPF_TORCH_THREADS: ${MAPF_TORCH_THREADS:-1}
      # θ⁻ kept in the `state` volume: a restarted averager serves its version and goes on,
      # and joiners start from it (the env and agent workers name themselves per replica,
      # so only the averager, one per team, keeps state here).
      MAPF_STATE_DIR: /data/state
    volumes:
      - state:/data/state

  env_worker:
    # No MAPF_SERVICE_ID / MAPF_ENV_ID default: each replica is <hostname>-<pid>, so
    # `--scale env_worker=N` works (each counts its own global step: docs/services.md).
    <<: *mapf-service
    command: ["python", "-m", "services.env_worker"]
    environment:
      <<: *mapf-env
      MAPF_ENV_ID:
      MAPF_SEED:
      MAPF_ACTION_DEADLINE_S: ${MAPF_ACTION_DEADLINE_S:-1.0}
      MAPF_RESEND_AFTER_S: ${MAPF_RESEND_AFTER_S:-0.2}
      MAPF_MAX_EPISODES: ${MAPF_MAX_EPISODES:-0}
      MAPF_MINUTES: ${MAPF_MINUTES:-0}
      MAPF_WORKER_QUERY_TIMEOUT_S: ${MAPF_WORKER_QUERY_TIMEOUT_S:-1.0}
      MAPF_ACT_QUEUE: ${MAPF_ACT_QUEUE:-1024}

  agent_worker:
    # No MAPF_SERVICE_ID and no container_name: every replica names itself <hostname>-<pid>,
    # so `--scale agent_worker=N` works. No MAPF_SEED either: the acting rng then differs
    # per replica (preset seed + crc32(service id)).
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
    # MAPF_DEVICE=cuda needs a CUDA image (TORCH_INDEX_URL) and the GPU handed in:
    # deploy:
    #   resources:
    #     reservations:
    #       devices: [{driver: nvidia, count: 1, capabilities: [gpu]}]

  recorder:
    # The run directory (settings.json, metrics.jsonl, tb/, target.pt) in the `runs` volume:
    #   docker compose -f deploy/compose.yaml run --rm --no-deps recorder \
    #     mapf eval /data/runs/${MAPF_RUN:-default} --shape x
    <<: *mapf-service
    command: ["python", "-m", "services.recorder"]
    environment:
      <<: *mapf-env
      MAPF_SERVICE_ID: recorder-${MAPF_TEAM:-0}
      MAPF_RUN_DIR: /data/runs/${MAPF_RUN:-default}
      MAPF_TARGET_EVERY_S: ${MAPF_TARGET_EVERY_S:-30}
    volumes:
      - runs:/data/runs

  view:
    # The live web page (`mapf view`, docs/usage.md) of this run, on this host only:
    # http://127.0.0.1:${VIEW_PORT:-8765}/. Read-only: it subscribes and watches, and the env
    # worker sends grid frames only while a page is open. Behind the secure router give it
    # the monitor role (MAPF_ZENOH__CONFIG_FILE=/etc/zenoh/mapf/client.monitor.json5).
    <<: *mapf-service
    command: ["mapf", "view"]
    environment:
      <<: *mapf-env
      # All interfaces inside the container, so the port below reaches it; the host
      # publishes it on loopback only.
      MAPF_VIEW_LISTEN: 0.0.0.0:8765
    ports:
      - "127.0.0.1:${VIEW_PORT:-8765}:8765"

volumes:
  checkpoints:
  runs:
  state:
