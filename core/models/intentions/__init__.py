"""The intention families: `junction_exit` (which of 12 exit sectors) and `lane_sequence` (which
candidate lane sequence), one candidate-scoring MLP (config.py, inputs.py, model.py)."""
