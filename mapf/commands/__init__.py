"""The shells behind each `mapf` sub-command (argument parsing, files, clocks, progress)."""
