"""What every learned model shares behind the PredictionModel interface: its network, the hooks the
training loop reports through, the weights and ONNX graph as artifacts (exported once per fit and
kept, so re-saving a model does not re-export it), loading them back, and warm starts."""

from __future__ import annotations

import dataclasses
import io
from abc import abstractmethod
from typing import Any

import torch
from torch import nn

from core.errors import ConfigError
from core.models.base import PredictionModel
from core.models.neural.training import BatchedDataset, Checkpointer, Progress, TrainingConfig, fit, training_fields

# Config fields that do not change the network's shape (a warm start may differ in them): training's,
# and the losses'.
_NOT_ARCHITECTURE = {f.name for f in dataclasses.fields(TrainingConfig)} | {
    "init_weights", "loss", "mode_loss_weight", "top_loss_weight", "central_loss_weight", "mirror"}


class TorchModel(PredictionModel):
    def __init__(self, config: Any = None, params: dict[str, Any] | None = None) -> None:
        super().__init__(config, params)
        self.net: nn.Module = self.build_net()
        self.progress: Progress | None = None
        self.checkpoint: Checkpointer | None = None  # per-epoch state, so a retried task resumes
        self._files: dict[str, bytes] | None = None

    @abstractmethod
    def build_net(self) -> nn.Module:
        """A freshly initialised network for this config."""

    @abstractmethod
    def export_onnx(self) -> bytes:
        """The network as an ONNX graph (core.models.neural.onnx_export)."""

    def new_weights(self) -> dict[str, torch.Tensor] | None:
        """Call at the start of fit: forgets exported artifacts and hands over a pending warm start."""
        self._files = None
        return self.params.pop("_warm_state", None)

    def fit_network(self, dataset: BatchedDataset, groups: Any) -> dict[str, Any]:
        """Train a freshly built network (a second fit starts afresh too), or the pending warm start, on
        `dataset` through the one loop, with the model's `loss`; record the fit and the ONNX signature
        (the model's `signature()`) in params."""
        initial = self.new_weights()
        self.net = self.build_net()
        result = fit(self.net, dataset, groups, self.loss, training_fields(self.config), self.progress,
                     initial_state=initial, checkpoint=self.checkpoint)
        self.params["fit"] = result.report()
        self.params["warm_started"] = initial is not None
        self.params["signature"] = self.signature()
        return self.params["fit"]

    def artifacts(self) -> dict[str, bytes]:
        if self._files is None:
            buf = io.BytesIO()
            torch.save(self.net.state_dict(), buf)
            self._files = {"state_dict.pt": buf.getvalue(), "model.onnx": self.export_onnx()}
        return self._files

    def load_artifacts(self, files: dict[str, bytes]) -> None:
        if "state_dict.pt" not in files:
            raise ConfigError("model files lack state_dict.pt", model=self.name, files=sorted(files))
        state = torch.load(io.BytesIO(files["state_dict.pt"]), map_location="cpu", weights_only=True)
        self.net.load_state_dict(state)
        self._files = dict(files)

    def architecture(self) -> dict[str, Any]:
        return {k: v for k, v in dataclasses.asdict(self.config).items() if k not in _NOT_ARCHITECTURE}

    def warm_start_from(self, other: PredictionModel) -> bool:
        if type(other) is not type(self) or other.architecture() != self.architecture():
            return False
        self.params["_warm_state"] = {k: v.clone() for k, v in other.net.state_dict().items()}
        return True
