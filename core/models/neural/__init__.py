"""Learned prediction models (PyTorch): networks, the one training loop, ONNX export.

Only this package imports torch; numpy-side input transforms live in core.models.inputs so that an
onboard runtime that runs the ONNX files needs no torch.
"""
