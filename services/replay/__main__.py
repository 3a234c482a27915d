"""`python -m services.replay`: the team's central replay memory."""

from services.common import exit_now, service_main
from services.replay.settings import ReplaySettings

if __name__ == "__main__":
    exit_now(service_main("replay", ReplaySettings, "services.replay.service"))
