#!/usr/bin/env bash
# A team under `docker compose`, for real: engine, image, up, scale agent workers 1 → 3 → 1,
# down, up again (the replay restores its checkpoint), down -v. The scenario itself is the
# pytest test tests/deploy/test_compose_e2e.py (marker `docker`), which calls `prepare` and
# `stop-engine` below.
#   bash scripts/compose_e2e.sh                # prepare, run the scenario, stop what it started
#   bash scripts/compose_e2e.sh prepare        # engine + images only; prints one JSON line
#   bash scripts/compose_e2e.sh stop-engine    # stop dockerd if `prepare` started it
#   bash scripts/compose_e2e.sh clean          # also remove the images this script built
#
# prepare: starts dockerd (vfs storage, no iptables: what these machines allow) if no engine
# answers, installing Debian's docker.io, docker-compose and mmdebstrap first when missing;
# pulls python:3.11-slim, and only when that fails builds a Debian base image (mmdebstrap +
# docker import) and builds on it with deploy/compose.local.yaml (local torch wheel, the
# host's CA bundle, --network host, the router from the project's image). It never touches
# containers or images it did not create: the scenario runs as its own compose project and
# tags its image mapf-dqn:e2e.
set -euo pipefail
shopt -s inherit_errexit
cd "$(dirname "$0")/.."

STATE="${MAPF_E2E_STATE:-/tmp/mapf-compose-e2e}"
IMAGE="${DQN_IMAGE:-mapf-dqn:e2e}"
BASE_IMAGE=mapf-base:bookworm
OFFICIAL_IMAGE=python:3.11-slim
TORCH_VERSION="${TORCH_VERSION:-2.13.0}"
mkdir -p "$STATE"

log() { echo "compose_e2e: $*" >&2; }
die() { log "$*"; exit 1; }

apt_install() {
  [ "$(id -u)" -eq 0 ] || die "needs $* (apt-get install $*) and is not root"
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y -q --no-install-recommends "$@" >/dev/null 2>&1 || {
    apt-get update -q >/dev/null 2>&1 || true
    apt-get install -y -q --no-install-recommends "$@" >&2
  }
}

# overlay2 where the kernel and the backing filesystem allow it, else vfs. Under vfs every
# image layer and every container is a full copy of the filesystem (1.5 GB each for this
# image: a scaled team of 8 containers needs ~25 GB); overlay2 stores only the differences.
# MAPF_E2E_STORAGE_DRIVER names one driver and skips the other.
start_engine() {
  if docker info >/dev/null 2>&1; then return 0; fi
  command -v dockerd >/dev/null 2>&1 || { log "installing docker.io"; apt_install docker.io; }
  local driver
  for driver in ${MAPF_E2E_STORAGE_DRIVER:-overlay2 vfs}; do
    log "starting dockerd ($driver storage, --iptables=false); log in $STATE/dockerd.log"
    dockerd --storage-driver="$driver" --iptables=false >"$STATE/dockerd.log" 2>&1 &
    echo $! >"$STATE/dockerd.pid"
    for _ in $(seq 120); do
      docker info >/dev/null 2>&1 && return 0
      kill -0 "$(cat "$STATE/dockerd.pid")" 2>/dev/null || break
      sleep 0.5
    done
    tail -n 5 "$STATE/dockerd.log" >&2
    stop_engine
  done
  die "dockerd did not start with storage driver(s) ${MAPF_E2E_STORAGE_DRIVER:-overlay2 vfs}"
}

# Images of earlier builds that lost their tag to a newer one: this script's (they carry the
# base image's label), never anyone else's.
prune_own_dangling() {
  docker image prune -f --filter "label=org.mapf-dqn.created-by=compose_e2e" >/dev/null
}

# A clear stop before the engine fails half-way with "no space left on device".
check_disk() {
  local root driver need_gb free_gb
  root="$(docker info -f '{{.DockerRootDir}}')"
  driver="$(docker info -f '{{.Driver}}')"
  need_gb="$([ "$driver" = vfs ] && echo 30 || echo 6)"
  free_gb="$(df -P -BG "$root" | awk 'NR == 2 {sub("G", "", $4); print $4}')"
  [ "$free_gb" -ge "$need_gb" ] || die "$root has ${free_gb} GB free; the scenario needs" \
    "~${need_gb} GB with the $driver storage driver" \
    "(free some: \`docker image prune\`, \`bash $0 clean\`)"
}

# Containers, networks and volumes of scenario projects (mapf-e2e-*) that an interrupted run
# left behind: a restarted engine brings their containers back, and they hold the ports.
remove_stale_projects() {
  local project
  for project in $(docker ps -a --format '{{.Label "com.docker.compose.project"}}' | sort -u); do
    case "$project" in mapf-e2e-*) ;; *) continue ;; esac
    log "removing $project, left by an interrupted run"
    docker ps -aq --filter "label=com.docker.compose.project=$project" | xargs -r docker rm -f >/dev/null
    docker network ls -q --filter "label=com.docker.compose.project=$project" \
      | xargs -r docker network rm >/dev/null
    docker volume ls -q --filter "label=com.docker.compose.project=$project" \
      | xargs -r docker volume rm >/dev/null
  done
}

stop_engine() {
  [ -f "$STATE/dockerd.pid" ] || return 0
  local pid
  pid="$(cat "$STATE/dockerd.pid")"
  rm -f "$STATE/dockerd.pid"
  kill -0 "$pid" 2>/dev/null || return 0
  log "stopping the dockerd this script started (pid $pid)"
  kill "$pid"
  for _ in $(seq 60); do kill -0 "$pid" 2>/dev/null || return 0; sleep 0.5; done
  kill -9 "$pid" 2>/dev/null || true
}

# The torch wheel pip would take on the host (its find-links folders), for the image.
find_torch_wheel() {
  local dirs d
  dirs="${PIP_FIND_LINKS:-} $(pip config get global.find-links 2>/dev/null || true)"
  for d in $dirs /opt/wheels; do
    d="${d#file://}"
    compgen -G "$d/torch-${TORCH_VERSION}+cpu-cp311-*.whl" >/dev/null 2>&1 || continue
    compgen -G "$d/torch-${TORCH_VERSION}+cpu-cp311-*.whl" | head -n 1
    return 0
  done
  return 1
}

local_build_inputs() {
  if ! docker image inspect "$BASE_IMAGE" >/dev/null 2>&1; then
    command -v mmdebstrap >/dev/null 2>&1 || { log "installing mmdebstrap"; apt_install mmdebstrap; }
    log "building $BASE_IMAGE from Debian packages (mmdebstrap)"
    mmdebstrap --quiet --variant=minbase --include=python3,python3-venv,ca-certificates \
      bookworm "$STATE/rootfs.tar" >&2
    docker import --change 'LABEL org.mapf-dqn.created-by=compose_e2e' \
      "$STATE/rootfs.tar" "$BASE_IMAGE" >/dev/null
    rm -f "$STATE/rootfs.tar"
  fi
  local wheel ca
  wheel="$(find_torch_wheel)" || die "no torch-${TORCH_VERSION}+cpu cp311 wheel in pip's find-links"
  cp -f "$wheel" deploy/local/
  ca="${PIP_CERT:-${SSL_CERT_FILE:-/etc/ssl/certs/ca-certificates.crt}}"
  [ -f "$ca" ] || die "no CA bundle at $ca (set PIP_CERT)"
  cp -f "$ca" deploy/local/ca-bundle.crt
  echo "$(basename "$wheel")"
}

compose_files() {
  if [ "$(cat "$STATE/mode" 2>/dev/null)" = local ]; then
    echo "-f deploy/compose.yaml -f deploy/compose.local.yaml"
  else
    echo "-f deploy/compose.yaml"
  fi
}

build_image() {
  # Built once (by the replay service's section); the other services share the tag.
  local t0 t1
  t0=$(date +%s.%N)
  # shellcheck disable=SC2046
  DQN_IMAGE="$IMAGE" docker-compose -p mapf-e2e-build $(compose_files) build replay >&2
  t1=$(date +%s.%N)
  python3 -c "print(round($t1 - $t0, 1))"
}

prepare() {
  bash scripts/compose_check.sh --install
  start_engine
  remove_stale_projects
  local mode=official wheel=""
  if ! docker image inspect "$OFFICIAL_IMAGE" >/dev/null 2>&1 \
      && ! timeout 60 docker pull -q "$OFFICIAL_IMAGE" >/dev/null 2>&1; then
    mode=local
  fi
  echo "$mode" >"$STATE/mode"
  prune_own_dangling
  check_disk
  if [ "$mode" = local ]; then
    log "$OFFICIAL_IMAGE cannot be pulled: local base image, torch wheel and router"
    wheel="$(local_build_inputs)"
    export PYTHON_IMAGE="$BASE_IMAGE" TORCH_WHEEL="$wheel" BUILD_CA=ca-bundle.crt
  fi
  local cold warm size driver
  cold="$(build_image)"
  warm="$(build_image)"
  prune_own_dangling
  size="$(docker image inspect -f '{{.Size}}' "$IMAGE")"
  driver="$(docker info -f '{{.Driver}}')"
  # shellcheck disable=SC2046
  echo "{\"mode\": \"$mode\", \"image\": \"$IMAGE\", \"image_bytes\": $size," \
       "\"build_s\": $cold, \"rebuild_s\": $warm, \"storage_driver\": \"$driver\"," \
       "\"compose_files\": \"$(compose_files)\", \"torch_wheel\": \"$wheel\"}"
}

case "${1:-all}" in
  prepare) prepare ;;
  stop-engine) stop_engine ;;
  clean)
    docker image rm -f "$IMAGE" "$BASE_IMAGE" >/dev/null 2>&1 || true
    stop_engine ;;
  all)
    trap stop_engine EXIT
    bash scripts/bootstrap.sh
    .venv/bin/pytest -q -p no:cacheprovider -m docker tests/deploy/test_compose_e2e.py -s ;;
  *) die "usage: $0 [prepare|stop-engine|clean]" ;;
esac
