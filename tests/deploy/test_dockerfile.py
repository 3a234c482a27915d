"""deploy/Dockerfile: CPU torch before the project, a non-root user, COPYs that exist."""

from __future__ import annotations

import importlib.metadata
import re

from tests.deploy.compose_files import DOCKERFILE, ROOT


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
    project = re.compile(r'pip install "?\.(\[\w+\])?"?(\s|$)')  # the project, extras or not
    project_at = next(i for i, a in enumerate(runs) if project.search(a))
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
    assert {"pyproject.toml", "mapf/", "services/"} <= set(copied)
    for src in copied:
        assert (ROOT / src).exists(), f"COPY {src}: missing in the build context"
        assert src.rstrip("/") not in ignored, f"COPY {src}: excluded by .dockerignore"
