"""The pedestrian family: social attention over the nearest neighbours (config.py, inputs.py, model.py)."""
