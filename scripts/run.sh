#!/usr/bin/env bash
# The main job: creates .venv if missing, trains the `small` team on this machine, evaluates it.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
exec .venv/bin/mapf train --local --preset small --minutes 15 "$@"
