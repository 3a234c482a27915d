"""deploy/: `docker-compose config` of both compose files against the settings, router and image."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import os
import re
import shutil
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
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
_MODULE_CMD = re.compile(r"^services\.([a-z_]+)$")
_INTERPOLATED = re.compile(r"\$\{(MAPF_[A-Z0-9_]+)")
_ENV_LINE = re.compile(r"^\s*(#\s*)?(MAPF_[A-Z0-9_]+)=(.*)$")


# ---- running docker-compose ------------------------------------------------------------------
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


def _yaml_to_json_command(compose_bin: str) -> list[str]:
    """A Python with PyYAML: docker-compose's own interpreter (python3-yaml is its dependency)."""
    first = Path(compose_bin).read_text(errors="replace").splitlines()[0]
    interp = first[2:].strip().split() if first.startswith("#!") else ["python3"]
    code = "import json, sys, yaml; json.dump(yaml.safe_load(sys.stdin), sys.stdout)"
    return [*interp, "-c", code]


def parse_yaml(text: str, compose_bin: str) -> Any:
    """PyYAML if this venv has it, else docker-compose's interpreter converts to JSON."""
    try:
        import yaml
    except ImportError:
        r = subprocess.run(
            _yaml_to_json_command(compose_bin), input=text, capture_output=True, text=True,
            timeout=60, check=True,
        )
        return json.loads(r.stdout)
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
    out = parse_yaml(r.stdout, compose_bin)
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


@pytest.fixture(scope="session")
def rendered(compose_bin: str, tmp_path_factory: pytest.TempPathFactory) -> list[Rendered]:
    """Both files with their defaults, with deploy/.env.example, and with every example set."""
    everything = tmp_path_factory.mktemp("env") / "all.env"
    everything.write_text(_all_examples_env(tmp_path_factory.mktemp("conf")))
    out = [
        Rendered("compose defaults", COMPOSE, config(compose_bin, COMPOSE)),
        Rendered("compose .env.example", COMPOSE, config(compose_bin, COMPOSE, ENV_EXAMPLE)),
        Rendered("compose every example", COMPOSE, config(compose_bin, COMPOSE, everything)),
    ]
    for label, env_file in (("defaults", None), (".env.example", ENV_EXAMPLE), ("all", everything)):
        doc = config(compose_bin, AGENTS, env_file, ("router",), MAPF_HUB=HUB)
        out.append(Rendered(f"agents {label}", AGENTS, doc))
    return out


def env_example_lines() -> list[tuple[str, str, bool]]:
    """(name, value, commented) of every MAPF_NAME=value line of deploy/.env.example."""
    out = []
    for line in ENV_EXAMPLE.read_text().splitlines():
        m = _ENV_LINE.match(line)
        if m:
            out.append((m.group(2), m.group(3).strip(), m.group(1) is not None))
    return out


def _all_examples_env(tmp: Path) -> str:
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
            m = _MODULE_CMD.match(str(cmd[2]))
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


# ---- (a) both files are valid compose files -------------------------------------------------
def test_compose_services(rendered: list[Rendered]) -> None:
    for r in rendered:
        if r.file == COMPOSE:
            assert set(r.services) == {
                "router", "replay", "target_averager", "env_worker", "agent_worker", "recorder",
            }, r.name
            for name in ("replay", "target_averager", "env_worker", "agent_worker"):
                dep = r.services[name]["depends_on"]
                assert dep == {"router": {"condition": "service_healthy"}}, (r.name, name)
        else:
            assert set(r.services) == {"agent_worker", "router", "agent_worker_routed"}, r.name
            assert r.services["router"].get("profiles") == ["router"]
            assert r.services["agent_worker_routed"].get("profiles") == ["router"]
            assert "profiles" not in r.services["agent_worker"]


def test_agents_file_needs_the_hub(compose_bin: str) -> None:
    r = run_config(compose_bin, AGENTS)
    assert r.returncode != 0
    assert "set MAPF_HUB=tcp/<hub-host>:7447" in r.stderr


# ---- (b) every command is `python -m services.<name>` ----------------------------------------
def test_commands_are_service_modules(rendered: list[Rendered]) -> None:
    for r in rendered:
        seen = set()
        for name, module, spec in python_services(r):
            assert module in SETTINGS, (r.name, name, module)
            if r.file == COMPOSE:
                assert module == name, f"{r.name}: service {name} runs services.{module}"
            assert importlib.util.find_spec(f"services.{module}.__main__") is not None
            assert spec["build"]["dockerfile"] == "deploy/Dockerfile"
            assert Path(spec["build"]["context"]).resolve() == ROOT
            seen.add(module)
        assert seen == (set(SETTINGS) if r.file == COMPOSE else {"agent_worker"}), r.name
        # One image for every service.
        images = {spec["image"] for _, _, spec in python_services(r)}
        assert len(images) == 1, (r.name, images)


# ---- (c) the router image is the Python package's version ------------------------------------
def test_zenoh_image_matches_the_python_package(rendered: list[Rendered]) -> None:
    version = importlib.metadata.version("eclipse-zenoh")
    for r in rendered:
        routers = [
            s for s in r.services.values() if str(s.get("image", "")).startswith(ZENOH_IMAGE)
        ]
        assert routers, r.name
        for spec in routers:
            assert spec["image"] == f"{ZENOH_IMAGE}:{version}", r.name


# ---- (d) every MAPF_* variable is a setting, and every environment loads ---------------------
def test_environment_variables_are_settings(rendered: list[Rendered]) -> None:
    for r in rendered:
        for name, module, spec in python_services(r):
            cls = SETTINGS[module]
            for var in environment(spec):
                assert var.startswith(ENV_PREFIX), f"{r.name}: {name} sets {var}"
                assert field_of(cls, var), f"{r.name}: {name} sets {var}, no {cls.__name__} field"


def test_agent_workers_name_themselves(rendered: list[Rendered]) -> None:
    for r in rendered:
        for name, module, spec in python_services(r):
            if module == "agent_worker":
                env = environment(spec)
                assert "MAPF_SERVICE_ID" not in env and "MAPF_SEED" not in env, (r.name, name)
                assert "container_name" not in spec, (r.name, name)
            if module == "env_worker":
                assert "MAPF_SERVICE_ID" not in environment(spec), r.name


def test_interpolated_variables_are_settings() -> None:
    """Every ${MAPF_…} of the raw compose files is some service's setting, or MAPF_HUB."""
    for file in (COMPOSE, AGENTS):
        for var in set(_INTERPOLATED.findall(file.read_text())):
            ok = var in COMPOSE_ONLY or any(field_of(c, var) for c in SETTINGS.values())
            assert ok, f"{file.name} interpolates {var}: not a setting of any service"
    assert "${MAPF_HUB:?" in AGENTS.read_text()


def test_env_example_variables(rendered: list[Rendered]) -> None:
    used: dict[str, set[str]] = {}
    for r in rendered:
        for _, module, spec in python_services(r):
            for var in environment(spec):
                used.setdefault(var, set()).add(module)
    names = [name for name, _, _ in env_example_lines()]
    assert len(names) == len(set(names)), "a variable is listed twice in .env.example"
    for name in names:
        if name in COMPOSE_ONLY:
            continue
        assert name in used, f".env.example documents {name}, which no compose service gets"
        for module in used[name]:
            assert field_of(SETTINGS[module], name), (name, module)
    # The other way round: each setting a compose file passes on is documented there,
    # except those the compose files fix (named in .env.example's comments).
    fixed = {"MAPF_SERVICE_ID", "MAPF_ZENOH__MULTICAST_SCOUTING", "MAPF_CHECKPOINT_DIR",
             "MAPF_RUN_DIR"}
    assert set(used) - set(names) <= fixed, set(used) - set(names) - fixed


def test_environments_load(rendered: list[Rendered], monkeypatch: pytest.MonkeyPatch) -> None:
    for r in rendered:
        for name, module, spec in python_services(r):
            with monkeypatch.context() as m:
                for k in list(os.environ):
                    if k.startswith(ENV_PREFIX):
                        m.delenv(k)
                for k, v in environment(spec).items():
                    if v is not None:  # a bare `KEY:` is passed through only when set
                        m.setenv(k, v)
                settings = load_settings(SETTINGS[module])
            assert settings.zenoh.mode == "client", (r.name, name)
            assert not settings.zenoh.multicast_scouting


def test_every_example_reaches_the_services(rendered: list[Rendered]) -> None:
    everything = next(r for r in rendered if r.name == "compose every example")
    env = {module: environment(spec) for _, module, spec in python_services(everything)}
    assert env["replay"]["MAPF_CAPACITY"] == "100000"
    assert env["agent_worker"]["MAPF_SLOTS"] == "4"
    assert json.loads(env["env_worker"]["MAPF_PRESET_OVERRIDES"] or "") == {
        "lr": 1e-3, "target_every": 100,
    }


# ---- (e) ports and volumes agree -------------------------------------------------------------
def _ports(spec: dict[str, Any]) -> list[tuple[str, int, int]]:
    """(host ip, published, target) of each port, in short or long syntax."""
    out = []
    for p in spec.get("ports", []):
        if isinstance(p, dict):
            out.append((str(p.get("host_ip", "")), int(p["published"]), int(p["target"])))
        else:
            parts = str(p).split("/")[0].split(":")
            ip = parts[0] if len(parts) == 3 else ""
            out.append((ip, int(parts[-2]), int(parts[-1])))
    return out


def _volumes(spec: dict[str, Any]) -> list[tuple[str, str, bool]]:
    """(source, target, read-only) of each volume, in short or long syntax."""
    out = []
    for v in spec.get("volumes", []):
        if isinstance(v, dict):
            out.append((str(v.get("source", "")), str(v["target"]), bool(v.get("read_only"))))
        else:
            parts = str(v).split(":")
            out.append((parts[0], parts[1], len(parts) > 2 and "ro" in parts[2].split(",")))
    return out


def _router_port() -> int:
    import zenoh

    conf = zenoh.Config.from_file(str(ROUTER_CONF))
    listen = json.loads(conf.get_json("listen/endpoints"))
    assert isinstance(listen, list) and len(listen) == 1, listen
    m = re.fullmatch(r"tcp/(?:\[[^\]]*\]|[^:]+):(\d+)", listen[0])
    assert m, listen
    return int(m.group(1))


def test_router_config() -> None:
    import zenoh

    conf = zenoh.Config.from_file(str(ROUTER_CONF))
    assert json.loads(conf.get_json("mode")) == "router"
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert _router_port() == 7447


def test_router_ports_and_config_mount(rendered: list[Rendered]) -> None:
    port = _router_port()
    for r in rendered:
        router = r.services["router"]
        cmd = [str(c) for c in router["command"]]
        conf_in = cmd[cmd.index("-c") + 1]
        mounts = {t: (s, ro) for s, t, ro in _volumes(router)}
        assert conf_in in mounts, (r.name, cmd)
        src, ro = mounts[conf_in]
        assert ro and Path(src).resolve() == ROUTER_CONF, (r.name, src)
        rest = int(cmd[cmd.index("--rest-http-port") + 1])
        health = " ".join(router["healthcheck"]["test"])
        assert "wget" in health and f":{rest}/" in health, health
        if r.file == COMPOSE:
            ports = _ports(router)
            assert ("", port, port) in ports, ports  # the hub, on every interface
            assert any(t == rest for _, _, t in ports), ports
        for name, _, spec in python_services(r):
            connect = environment(spec)["MAPF_ZENOH__CONNECT"]
            if r.file == COMPOSE or name == "agent_worker_routed":
                assert connect == f"tcp/router:{port}", (r.name, name)
            else:
                assert connect == HUB, (r.name, name)
        if r.file == AGENTS:
            assert cmd[cmd.index("-e") + 1] == HUB


@pytest.mark.parametrize(("service", "var"), [("replay", "MAPF_CHECKPOINT_DIR"),
                                              ("recorder", "MAPF_RUN_DIR")])
def test_data_volumes(rendered: list[Rendered], service: str, var: str) -> None:
    mkdir = re.search(r"mkdir -p ([^\n&\\]+)", DOCKERFILE.read_text())
    assert mkdir is not None
    for r in (x for x in rendered if x.file == COMPOSE):
        spec = r.services[service]
        path = environment(spec)[var]
        assert path is not None, (r.name, var)
        mounts = {t: s for s, t, _ in _volumes(spec)}
        mount = next((t for t in mounts if path == t or path.startswith(t + "/")), None)
        assert mount is not None, (r.name, path, mounts)
        assert mounts[mount] in (r.doc.get("volumes") or {}), "not a named volume"
        # The image creates it for the non-root user (a new named volume takes its owner).
        assert mount in mkdir.group(1).split(), mkdir.group(1)


# ---- (f) the Dockerfile ---------------------------------------------------------------------
def _instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) of deploy/Dockerfile, continuation lines joined."""
    text = re.sub(r"\\\n", " ", DOCKERFILE.read_text())
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def test_dockerfile_torch_before_project() -> None:
    ins = _instructions()
    args = dict(a.split("=", 1) for w, a in ins if w == "ARG" and "=" in a)
    assert args["PYTHON_IMAGE"] == "python:3.11-slim"
    assert args["TORCH_INDEX_URL"] == "https://download.pytorch.org/whl/cpu"
    assert args["TORCH_VERSION"] == importlib.metadata.version("torch").split("+")[0]
    runs = [a for w, a in ins if w == "RUN"]
    torch_at = next(i for i, a in enumerate(runs) if "torch==" in a)
    assert '--index-url "${TORCH_INDEX_URL}"' in runs[torch_at]
    assert '"torch==${TORCH_VERSION}"' in runs[torch_at]
    project_at = next(i for i, a in enumerate(runs) if re.search(r"pip install \.(\s|$)", a))
    assert torch_at < project_at
    assert not any("-e ." in a or "--editable" in a for a in runs)


def test_dockerfile_runs_as_non_root() -> None:
    ins = _instructions()
    last_from = max(i for i, (w, _) in enumerate(ins) if w == "FROM")
    users = [a for w, a in ins[last_from:] if w == "USER"]
    assert users and users[-1] not in ("root", "0"), users
    assert not any(w == "ENTRYPOINT" for w, _ in ins[last_from:])
    assert not any(w == "VOLUME" for w, _ in ins)  # no source tree in a volume


def test_dockerfile_copies_what_exists() -> None:
    ignored = {
        line.strip().rstrip("/")
        for line in (ROOT / ".dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    }
    assert {".venv", "runs", ".git"} <= ignored
    copied = []
    for w, a in _instructions():
        if w == "COPY" and not a.startswith("--from"):
            *sources, _dest = a.split()
            copied += sources
    assert {"pyproject.toml", "mapf/", "services/", "bench/"} <= set(copied)
    for src in copied:
        assert (ROOT / src).exists(), f"COPY {src}: missing in the build context"
        assert src.rstrip("/") not in ignored, f"COPY {src}: excluded by .dockerignore"


# ---- one code path for `mapf up` and compose ---------------------------------------------------
def test_up_and_compose_configure_services_the_same_way(
    rendered: list[Rendered], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """Both start `python -m services.<name>` with MAPF_* variables only, read by one loader."""
    from mapf.cli import build_parser
    from mapf.commands.up_cmd import make_plan

    plan = make_plan(build_parser().parse_args(["up", "--out", str(tmp_path / "run")]))
    compose = next(r for r in rendered if r.name == "compose defaults")
    compose_modules = {module for _, module, _ in python_services(compose)}
    assert {s.service for s in plan.services} <= compose_modules
    for s in plan.services:
        mapf_vars = {k for k in s.env if k.startswith(ENV_PREFIX)}
        assert all(field_of(SETTINGS[s.service], v) for v in mapf_vars), (s.id, mapf_vars)
        with monkeypatch.context() as m:
            for k in list(os.environ):
                if k.startswith(ENV_PREFIX):
                    m.delenv(k)
            for k in mapf_vars:
                m.setenv(k, s.env[k])
            settings = load_settings(SETTINGS[s.service])
        assert settings.service_id == s.id and settings.preset == plan.cfg.name
