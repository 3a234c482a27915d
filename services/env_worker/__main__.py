"""`python -m services.env_worker`: training episodes driven by the live agent workers."""

from services.common import exit_now, service_main
from services.env_worker.settings import EnvSettings

if __name__ == "__main__":
    exit_now(service_main("env_worker", EnvSettings, "services.env_worker.service"))
