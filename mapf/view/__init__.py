"""`mapf view`: a local web page showing a training run live (issue 20)."""
