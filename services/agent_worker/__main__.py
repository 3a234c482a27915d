"""`python -m services.agent_worker`: a shard of the team's agent networks."""

import sys

from services.agent_worker.settings import AgentSettings
from services.common import service_main

if __name__ == "__main__":
    sys.exit(service_main("agent_worker", AgentSettings, "services.agent_worker.service"))
