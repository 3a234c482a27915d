"""Checks of deploy/: the Dockerfile, the compose files and the router config."""
