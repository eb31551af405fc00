"""Studies of many runs: compare, sweep, the generated scenario families, verify and acm."""
