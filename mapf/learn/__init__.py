"""Learning core: stacked per-slot Q-nets, double DQN, replay table, averaging, schedules."""
