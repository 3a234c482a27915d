"""MAPF-DQN: multi-agent pattern formation with per-agent DQNs."""
