"""Micro-benchmarks (wall-clock timing lives here, never in mapf.world or mapf.learn)."""
