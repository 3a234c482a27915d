"""deploy/: `docker-compose config` of both compose files against the settings and router."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest

from mapf.wire.settings import ENV_PREFIX
from tests.deploy.compose_files import (
    AGENTS,
    COMPOSE,
    COMPOSE_ONLY,
    DOCKERFILE,
    HUB,
    INTERPOLATED,
    LOCAL,
    ROOT,
    ROUTER_CONF,
    SETTINGS,
    ZENOH_IMAGE,
    Rendered,
    clean_env,
    env_example_lines,
    environment,
    field_of,
    load_with,
    parse_yaml,
    python_services,
    run_config,
)


# ---- (a) both files are valid compose files -------------------------------------------------
def test_compose_services(rendered: list[Rendered]) -> None:
    for r in rendered:
        if r.file == COMPOSE:
            assert set(r.services) == {
                "router", "replay", "target_averager", "env_worker", "agent_worker", "recorder",
                "view",
            }, r.name
            assert r.services["view"]["command"][:2] == ["mapf", "view"], r.name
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
        for var in set(INTERPOLATED.findall(file.read_text())):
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
             "MAPF_RUN_DIR", "MAPF_STATE_DIR"}
    assert set(used) - set(names) <= fixed, set(used) - set(names) - fixed


def test_environments_load(rendered: list[Rendered], monkeypatch: pytest.MonkeyPatch) -> None:
    for r in rendered:
        for name, module, spec in python_services(r):
            # A bare `KEY:` (None) is passed through only when set.
            settings = load_with(SETTINGS[module], environment(spec), monkeypatch)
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
                                              ("recorder", "MAPF_RUN_DIR"),
                                              ("target_averager", "MAPF_STATE_DIR")])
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


# ---- one code path for `mapf up` and compose ---------------------------------------------------
def test_up_and_compose_configure_services_the_same_way(
    rendered: list[Rendered], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """Both start `python -m services.<name>` with MAPF_* variables only, read by one loader."""
    from mapf.cli import build_parser
    from mapf.commands.up_plan import make_plan

    plan = make_plan(build_parser().parse_args(["up", "--out", str(tmp_path / "run")]))
    compose = next(r for r in rendered if r.name == "compose defaults")
    compose_modules = {module for _, module, _ in python_services(compose)}
    assert {s.service for s in plan.services} <= compose_modules
    for s in plan.services:
        mapf_vars = {k for k in s.env if k.startswith(ENV_PREFIX)}
        assert all(field_of(SETTINGS[s.service], v) for v in mapf_vars), (s.id, mapf_vars)
        settings = load_with(SETTINGS[s.service], {k: s.env[k] for k in mapf_vars}, monkeypatch)
        assert settings.service_id == s.id and settings.preset == plan.cfg.name


def test_local_override_builds_offline_with_its_own_router(compose_bin: str) -> None:
    """compose.local.yaml: every build on the host network with the offline build arguments
    (all declared by the Dockerfile), the router from the project's image on the same config."""
    r = subprocess.run(
        [compose_bin, "-f", str(COMPOSE), "-f", str(LOCAL), "config"], capture_output=True,
        text=True, timeout=120, cwd=ROOT, env=clean_env(TORCH_WHEEL="torch.whl", BUILD_CA="ca"),
    )
    assert r.returncode == 0, r.stderr
    services = parse_yaml(r.stdout)["services"]
    declared = set(re.findall(r"^ARG (\w+)", DOCKERFILE.read_text(), flags=re.M))
    for name, spec in services.items():
        build = spec["build"]
        assert build["network"] == "host", name
        assert Path(build["context"]).resolve() == ROOT, name
        args = build["args"]
        assert args["PYTHON_IMAGE"] == "mapf-base:bookworm" and args["TORCH_WHEEL"] == "torch.whl"
        assert set(args) <= declared, (name, set(args) - declared)
        assert spec["image"] == "mapf-dqn:latest", name
    router = services["router"]
    cmd = [str(c) for c in router["command"]]
    assert cmd[:2] == ["mapf", "router"]
    mounts = {t: s for s, t, _ in _volumes(router)}
    assert Path(mounts[cmd[cmd.index("--config") + 1]]).resolve() == ROUTER_CONF
    assert cmd[cmd.index("--listen") + 1] == f"tcp/0.0.0.0:{_router_port()}"
    assert "wget" not in " ".join(router["healthcheck"]["test"])
