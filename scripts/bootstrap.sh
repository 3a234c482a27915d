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
# The live view's browser test drives Debian's chromium (Playwright's own download cannot work
# here); install it when missing and we may, else that one test skips and says why.
if ! command -v chromium >/dev/null 2>&1 && [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null; then
  apt-get install -y -q --no-install-recommends chromium >/dev/null 2>&1 || {
    apt-get update -q >/dev/null 2>&1 || true
    apt-get install -y -q --no-install-recommends chromium >/dev/null 2>&1 ||
      echo "bootstrap: could not install chromium; the browser test will skip" >&2
  }
fi
