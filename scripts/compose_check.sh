#!/usr/bin/env bash
# Validate deploy/compose.yaml, compose.agents.yaml and compose.team.yaml with `docker-compose config`
# (no Docker engine needed). Installs Debian's docker-compose (1.29) if it is missing: the
# PyPI package does not install on Python 3.11.
#   bash scripts/compose_check.sh            # install if needed, then check both files
#   bash scripts/compose_check.sh --install  # only make sure docker-compose is there
set -euo pipefail
cd "$(dirname "$0")/.."

install_compose() {
  command -v docker-compose >/dev/null 2>&1 && return 0
  if [ "$(id -u)" -ne 0 ]; then
    echo "compose_check: docker-compose missing and not root: apt-get install docker-compose" >&2
    return 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y -q --no-install-recommends docker-compose >/dev/null 2>&1 || {
    apt-get update -q >/dev/null 2>&1 || true
    apt-get install -y -q --no-install-recommends docker-compose
  }
  command -v docker-compose >/dev/null 2>&1
}

install_compose
[ "${1:-}" = "--install" ] && exit 0

export MAPF_HUB="${MAPF_HUB:-tcp/hub.example:7447}"
for f in deploy/compose.yaml deploy/compose.agents.yaml; do
  docker-compose -f "$f" config -q
  docker-compose -f "$f" --env-file deploy/.env.example config -q
  echo "compose_check: $f ok"
done
docker-compose -f deploy/compose.agents.yaml --profile router config -q
echo "compose_check: deploy/compose.agents.yaml --profile router ok"
MAPF_TEAM=1 docker-compose -f deploy/compose.team.yaml --env-file deploy/.env.example config -q
echo "compose_check: deploy/compose.team.yaml (MAPF_TEAM=1) ok"
docker-compose -f deploy/compose.yaml -f deploy/compose.local.yaml config -q
echo "compose_check: deploy/compose.yaml + deploy/compose.local.yaml ok"
