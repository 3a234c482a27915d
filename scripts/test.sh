#!/usr/bin/env bash
# The test command: creates .venv if missing, then lint, type-check and every test (slow ones too).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
.venv/bin/ruff check mapf services tests scripts
.venv/bin/mypy mapf services tests scripts
exec .venv/bin/pytest -q -p no:cacheprovider --durations=10 "$@"
