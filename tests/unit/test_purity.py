"""mapf.world and mapf.learn import without zenoh, environment reads or clocks (DESIGN §6)."""

from __future__ import annotations

import ast
import pkgutil
import subprocess
import sys
from pathlib import Path

import mapf.learn
import mapf.world

ROOT = Path(__file__).resolve().parents[2]
PURE = ("mapf.world", "mapf.learn")


def _modules() -> list[str]:
    names: list[str] = []
    for pkg in (mapf.world, mapf.learn):
        names.append(pkg.__name__)
        names += [f"{pkg.__name__}.{m.name}" for m in pkgutil.iter_modules(pkg.__path__)]
    return names


def test_pure_packages_import_with_zenoh_blocked() -> None:
    blocker = (
        "import sys, importlib.abc\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'zenoh' or name.startswith('zenoh.'):\n"
        "            raise ImportError('zenoh is blocked in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import importlib\n"
        f"for m in {_modules()!r}:\n"
        "    importlib.import_module(m)\n"
        "assert not any(k == 'zenoh' or k.startswith('zenoh.') for k in sys.modules)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", blocker], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_pure_sources_use_no_env_or_clock() -> None:
    banned_attrs = {("os", "environ"), ("os", "getenv"), ("time", "time"),
                    ("time", "monotonic"), ("time", "perf_counter")}
    offenders = []
    for pkg in PURE:
        for path in (ROOT / pkg.replace(".", "/")).glob("*.py"):
            tree = ast.parse(path.read_text())
            for node in ast.walk(tree):
                if (
                    isinstance(node, ast.Attribute)
                    and isinstance(node.value, ast.Name)
                    and (node.value.id, node.attr) in banned_attrs
                ):
                    offenders.append(f"{path.name}:{node.lineno} {node.value.id}.{node.attr}")
                if isinstance(node, ast.Import | ast.ImportFrom):
                    mod = node.module if isinstance(node, ast.ImportFrom) else node.names[0].name
                    if mod and mod.split(".")[0] == "zenoh":
                        offenders.append(f"{path.name}:{node.lineno} imports zenoh")
    assert offenders == []
