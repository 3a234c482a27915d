#!/usr/bin/env bash
# The main job: creates .venv if missing, then trains the `small` team on this machine with the
# distributed system (`mapf up`: a zenoh router, replay, averager, env and agent workers as
# local processes) and evaluates it. Extra arguments go to `mapf up`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
exec .venv/bin/mapf up --preset small --minutes 15 "$@"
