"""Benchmarks run by ``safe-traj bench TARGET --json FILE`` (commands, not tests)."""
