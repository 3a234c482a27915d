"""`python -m services.agent_worker`: a shard of the team's agent networks."""

from services.agent_worker.settings import AgentSettings
from services.common import exit_now, service_main

if __name__ == "__main__":
    exit_now(service_main("agent_worker", AgentSettings, "services.agent_worker.service"))
