"""The vectorized, multi-modal scene model: the target's history, its nearest neighbours and the lane
graph around it as polylines, encoded with attention, decoded into K trajectories with probabilities
(config.py, inputs.py, net.py, model.py; docs/models.md)."""
