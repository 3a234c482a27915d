"""`python -m services.recorder`: a run's metrics and θ⁻ into a run directory `mapf eval` reads."""

from services.common import exit_now, service_main
from services.recorder.settings import RecorderSettings

if __name__ == "__main__":
    exit_now(service_main("recorder", RecorderSettings, "services.recorder.service"))
