"""`python -m services.target_averager`: θ⁻ = slot-weighted mean of the team's workers."""

import sys

from services.common import service_main
from services.target_averager.settings import AveragerSettings

if __name__ == "__main__":
    sys.exit(service_main("target_averager", AveragerSettings, "services.target_averager.service"))
