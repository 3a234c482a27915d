#!/usr/bin/env bash
# Create .venv if missing: CPU torch 2.13.0 first (so no CUDA build is pulled), then the project.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ] || [ ! -f .venv/.mapf-installed ] || [ pyproject.toml -nt .venv/.mapf-installed ]; then
  [ -x .venv/bin/python ] || python3 -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q "torch==2.13.0"
  .venv/bin/python -m pip install -q -e ".[test]"
  touch .venv/.mapf-installed
fi
