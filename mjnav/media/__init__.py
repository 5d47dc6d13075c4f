"""Pictures and videos of rollouts."""
