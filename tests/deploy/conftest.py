"""Fixtures of the deploy tests: docker-compose itself and the rendered compose files."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from tests.deploy.compose_files import (
    AGENTS,
    COMPOSE,
    ENV_EXAMPLE,
    HUB,
    ROOT,
    Rendered,
    all_examples_env,
    config,
)


@pytest.fixture(scope="session")
def compose_bin() -> str:
    """docker-compose, installed with apt (scripts/compose_check.sh --install) if missing."""
    found = shutil.which("docker-compose")
    if found:
        return found
    try:
        r = subprocess.run(
            ["bash", str(ROOT / "scripts" / "compose_check.sh"), "--install"],
            capture_output=True, text=True, timeout=600,
        )
    except subprocess.TimeoutExpired:
        pytest.skip("docker-compose missing and `apt-get install docker-compose` timed out")
    found = shutil.which("docker-compose")
    if not found:
        tail = (r.stdout + r.stderr).strip().splitlines()[-3:]
        pytest.skip(
            "docker-compose missing and `apt-get install -y docker-compose` failed "
            f"(no network or not root?): {' | '.join(tail)}"
        )
    return found


@pytest.fixture(scope="session")
def rendered(compose_bin: str, tmp_path_factory: pytest.TempPathFactory) -> list[Rendered]:
    """Both files with their defaults, with deploy/.env.example, and with every example set."""
    everything = tmp_path_factory.mktemp("env") / "all.env"
    everything.write_text(all_examples_env(tmp_path_factory.mktemp("conf")))
    out = [
        Rendered("compose defaults", COMPOSE, config(compose_bin, COMPOSE)),
        Rendered("compose .env.example", COMPOSE, config(compose_bin, COMPOSE, ENV_EXAMPLE)),
        Rendered("compose every example", COMPOSE, config(compose_bin, COMPOSE, everything)),
    ]
    for label, env_file in (("defaults", None), (".env.example", ENV_EXAMPLE), ("all", everything)):
        doc = config(compose_bin, AGENTS, env_file, ("router",), MAPF_HUB=HUB)
        out.append(Rendered(f"agents {label}", AGENTS, doc))
    return out
