"""What the deploy tests share: the files, the settings classes, `docker-compose config`."""

from __future__ import annotations

import os
import re
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import pytest
import yaml
from pydantic import BaseModel

from mapf.wire.settings import ENV_PREFIX, NESTED, ServiceSettings, load_settings
from services.agent_worker.settings import AgentSettings
from services.env_worker.settings import EnvSettings
from services.recorder.settings import RecorderSettings
from services.replay.settings import ReplaySettings
from services.target_averager.settings import AveragerSettings

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
COMPOSE = DEPLOY / "compose.yaml"
AGENTS = DEPLOY / "compose.agents.yaml"
TEAM_FILE = DEPLOY / "compose.team.yaml"  # one more team of a multi-team run
LOCAL = DEPLOY / "compose.local.yaml"  # override for hosts with no image registry
ENV_EXAMPLE = DEPLOY / ".env.example"
ROUTER_CONF = DEPLOY / "zenoh" / "router.json5"
DOCKERFILE = DEPLOY / "Dockerfile"
HUB = "tcp/hub.example.org:7447"
ZENOH_IMAGE = "eclipse/zenoh"

# The settings class of each service module (`python -m services.<module>`).
SETTINGS: dict[str, type[ServiceSettings]] = {
    "replay": ReplaySettings,
    "target_averager": AveragerSettings,
    "env_worker": EnvSettings,
    "agent_worker": AgentSettings,
    "recorder": RecorderSettings,
}
# MAPF_* names the compose files use for interpolation only, never as a service setting.
COMPOSE_ONLY = {"MAPF_HUB"}
MODULE_CMD = re.compile(r"^services\.([a-z_]+)$")
INTERPOLATED = re.compile(r"\$\{(MAPF_[A-Z0-9_]+)")
ENV_LINE = re.compile(r"^\s*(#\s*)?(MAPF_[A-Z0-9_]+)=(.*)$")


S = TypeVar("S", bound=ServiceSettings)


def parse_yaml(text: str) -> Any:
    return yaml.safe_load(text)


def clean_env(**extra: str) -> dict[str, str]:
    """The environment for docker-compose: no MAPF_* or compose variables of the caller."""
    env = {k: v for k, v in os.environ.items() if k in ("PATH", "HOME", "LANG", "LC_ALL")}
    env.update(extra)
    return env


def run_config(
    compose_bin: str,
    file: Path,
    env_file: Path | None = None,
    profiles: tuple[str, ...] = (),
    **extra: str,
) -> subprocess.CompletedProcess[str]:
    cmd = [compose_bin, "-f", str(file)]
    if env_file is not None:
        cmd += ["--env-file", str(env_file)]
    for p in profiles:
        cmd += ["--profile", p]
    return subprocess.run(
        [*cmd, "config"], capture_output=True, text=True, timeout=120, cwd=ROOT,
        env=clean_env(**extra),
    )


def config(
    compose_bin: str,
    file: Path,
    env_file: Path | None = None,
    profiles: tuple[str, ...] = (),
    **extra: str,
) -> dict[str, Any]:
    """`docker-compose -f FILE config`, parsed."""
    r = run_config(compose_bin, file, env_file, profiles, **extra)
    assert r.returncode == 0, f"docker-compose config {file.name} failed:\n{r.stderr}"
    out = parse_yaml(r.stdout)
    assert isinstance(out, dict) and isinstance(out.get("services"), dict)
    return out


@dataclass(frozen=True)
class Rendered:
    """One resolved compose file: which file, with which inputs, and what came out."""

    name: str
    file: Path
    doc: dict[str, Any]

    @property
    def services(self) -> dict[str, dict[str, Any]]:
        return dict(self.doc["services"])


def env_example_lines() -> list[tuple[str, str, bool]]:
    """(name, value, commented) of every MAPF_NAME=value line of deploy/.env.example."""
    out = []
    for line in ENV_EXAMPLE.read_text().splitlines():
        m = ENV_LINE.match(line)
        if m:
            out.append((m.group(2), m.group(3).strip(), m.group(1) is not None))
    return out


def all_examples_env(tmp: Path) -> str:
    """deploy/.env.example with every commented example switched on (a real config file)."""
    conf = tmp / "client.json5"
    conf.write_text('{ mode: "client" }\n')
    lines = [f"MAPF_HUB={HUB}"]
    for name, value, _ in env_example_lines():
        if name == "MAPF_ZENOH__CONFIG_FILE":  # must exist where the settings are loaded
            value = str(conf)
        if name != "MAPF_HUB":
            lines.append(f"{name}={value}")
    return "\n".join(lines) + "\n"


def python_services(r: Rendered) -> Iterator[tuple[str, str, dict[str, Any]]]:
    """(service, module, spec) of every service that runs `python -m services.<module>`."""
    for name, spec in r.services.items():
        cmd = spec.get("command")
        if isinstance(cmd, list) and cmd[:2] == ["python", "-m"]:
            m = MODULE_CMD.match(str(cmd[2]))
            assert m, f"{r.name}: {name} runs {cmd}"
            yield name, m.group(1), spec


def environment(spec: dict[str, Any]) -> dict[str, str | None]:
    env = spec.get("environment") or {}
    if isinstance(env, list):  # KEY=VALUE list form
        env = dict(e.split("=", 1) if "=" in e else (e, None) for e in env)
    return {str(k): (None if v is None else str(v)) for k, v in env.items()}


def field_of(cls: type[BaseModel], var: str) -> bool:
    """Whether MAPF_A__B names the (nested) field a.b of cls."""
    if not var.startswith(ENV_PREFIX):
        return False
    model: type[BaseModel] | None = cls
    for part in var[len(ENV_PREFIX):].lower().split(NESTED):
        if model is None or part not in model.model_fields:
            return False
        ann = model.model_fields[part].annotation
        model = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    return True


def load_with(cls: type[S], env: dict[str, str | None], monkeypatch: pytest.MonkeyPatch) -> S:
    """`load_settings(cls)` with exactly the MAPF_* variables of `env` set (None: unset)."""
    with monkeypatch.context() as m:
        for k in list(os.environ):
            if k.startswith(ENV_PREFIX):
                m.delenv(k)
        for k, v in env.items():
            if v is not None:
                m.setenv(k, v)
        return load_settings(cls)
