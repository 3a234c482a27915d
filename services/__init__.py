"""Thin zenoh service shells around mapf."""
