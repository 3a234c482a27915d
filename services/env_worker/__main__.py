"""`python -m services.env_worker`: training episodes driven by the live agent workers."""

import sys

from services.common import service_main
from services.env_worker.settings import EnvSettings

if __name__ == "__main__":
    sys.exit(service_main("env_worker", EnvSettings, "services.env_worker.service"))
