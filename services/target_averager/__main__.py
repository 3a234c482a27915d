"""`python -m services.target_averager`: θ⁻ = slot-weighted mean of the team's workers."""

from services.common import exit_now, service_main
from services.target_averager.settings import AveragerSettings

if __name__ == "__main__":
    exit_now(service_main("target_averager", AveragerSettings, "services.target_averager.service"))
