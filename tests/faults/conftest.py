"""Fault tests use the integration fixtures: a real router, real service processes."""

from tests.integration.conftest import keys, monitor, open_client, router_endpoint, services

__all__ = ["keys", "monitor", "open_client", "router_endpoint", "services"]
