"""Planning: swing trajectories in space (and, later, step planning and gaits)."""
