"""Dynamic occupancy grid: one two-state hidden Markov model per cell."""
