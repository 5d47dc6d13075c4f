"""Training: A3C and PPO workers, the local (process) and Ray trainers on one shared
supervisor (``supervisor``), returns, the shared Adam, checkpoints."""
