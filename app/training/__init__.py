"""Training: configuration, prepared data, per-architecture tasks, losses and the trainer."""
