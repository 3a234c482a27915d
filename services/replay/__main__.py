"""`python -m services.replay`: the team's central replay memory."""

import sys

from services.common import service_main
from services.replay.service import SERVICE, ReplaySettings, run

if __name__ == "__main__":
    sys.exit(service_main(SERVICE, ReplaySettings, run))
