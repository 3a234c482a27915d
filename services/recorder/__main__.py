"""`python -m services.recorder`: a run's metrics and θ⁻ into a run directory `mapf eval` reads."""

import sys

from services.common import service_main
from services.recorder.settings import RecorderSettings

if __name__ == "__main__":
    sys.exit(service_main("recorder", RecorderSettings, "services.recorder.service"))
