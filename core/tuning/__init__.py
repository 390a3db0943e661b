"""Siamese auto-tuning of the trajectory cost weights θ per area (docs/trajectory-generation.md,
"Auto-tuning"): tuning data from logs, the shared-weight hinge objective in torch, and the
temperature that turns the tuned direction into posterior probabilities."""
