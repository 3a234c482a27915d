"""`python -m services.replay`: the team's central replay memory."""

import sys

from services.common import service_main
from services.replay.settings import ReplaySettings

if __name__ == "__main__":
    sys.exit(service_main("replay", ReplaySettings, "services.replay.service"))
