"""The learner: targets, training, checkpoints and learning."""
