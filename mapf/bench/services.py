"""A service (`python -m services.<name>`) started by a benchmark, with its log kept for errors."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the repository (mapf/bench/ is two below)


class ServiceProcess:
    """One service against `endpoint`: only the MAPF_* variables given, output to a temp file."""

    def __init__(self, service: str, endpoint: str, run: str, settings: dict[str, str]) -> None:
        env = {k: v for k, v in os.environ.items() if not k.startswith("MAPF_")}
        env.update({"MAPF_RUN": run, "MAPF_ZENOH__CONNECT": endpoint,
                    "MAPF_SERVICE_ID": f"bench-{service}", "MAPF_LOG_LEVEL": "WARNING",
                    "OMP_NUM_THREADS": "1", **settings})
        self.log = tempfile.TemporaryFile()  # noqa: SIM115 - closed in close()
        self.popen = subprocess.Popen([sys.executable, "-m", f"services.{service}"], cwd=ROOT,
                                      env=env, stdout=self.log, stderr=subprocess.STDOUT)

    def close(self) -> None:
        self.popen.terminate()
        try:
            self.popen.wait(10)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait(5)
        self.log.close()

    def failure(self) -> str:
        """The last lines it printed (why it did not come up)."""
        self.log.seek(0)
        return self.log.read().decode(errors="replace")[-2000:]
