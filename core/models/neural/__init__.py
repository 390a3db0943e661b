"""The learned families' shared PyTorch machinery: the one training loop (training.py, with its torch-free
TrainingConfig in training_config.py), the TorchModel base (weights as artifacts) and ONNX export.

Each learned family is a package of its own beside this one (core/models/lstm, intentions, pedestrian):
a torch-free config.py, its network and model, and numpy input builders (inputs.py) that the onboard
runtime shares, so a vehicle running the ONNX files needs no torch.
"""
