"""Controllers: the policy protocol, the low-level gait, the rod model, the AFC and the pothole strategy."""
