"""What every candidate-classification model shares (the junction-exit MLP in junction_exit.py and the
lane-sequence model in lane_sequence.py).

A classification model scores each candidate slot of a row (12 junction exit sectors, K lane sequences)
with one MLP shared across slots over [the obstacle's history encoding, the candidate's features], then
takes a softmax over the available slots, once. Apollo's reference junction model applies softmax twice
and has no mask; here masked slots get a large negative finite score, so a row with no candidate yields
all-zero probabilities rather than NaN, in torch and in the exported ONNX graph alike.

Inputs are built by numpy functions (core/models/intentions/inputs.py: `history_window` and each model's
candidate builder) that training, evaluation and the onboard runtime share; the ONNX graph takes (history,
candidates, mask) and returns probabilities.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from core.errors import ConfigError
from core.models.base import ClassPrediction, OutputKind, TrainingData, TrajectoryPrediction
from core.models.inputs import HISTORY_CHANNELS
from core.models.intentions.inputs import history_window
from core.models.neural import onnx_export
from core.models.neural.torch_model import TorchModel
from core.models.neural.training import (
    BatchedDataset,
    fit,
    training_fields,
)

PREDICT_BATCH = 1024
# Masked slots' score: finite, so softmax over a row with no candidate is uniform (then zeroed by the
# mask) instead of NaN; -1e9 is far below any real score and representable in bf16 and fp32.
MASKED_SCORE = -1e9


def _mlp(inp: int, hidden: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inp, hidden), nn.ReLU(), nn.Linear(hidden, out), nn.ReLU())


class CandidateNet(nn.Module):
    """Scores K candidate slots with one MLP shared across slots; masked softmax over them.

    The scorer's first layer acts on the concatenation [obstacle, candidate]; it is written as the sum
    of two projections broadcast over the slots, the same function without a shape-dependent expand,
    which keeps the batch and slot dimensions free in the exported graph."""

    def __init__(self, history_steps: int, candidate_dim: int, hidden: int, embed: int) -> None:
        super().__init__()
        self.history = _mlp(history_steps * len(HISTORY_CHANNELS), hidden, embed)
        self.candidate = _mlp(candidate_dim, hidden, embed)
        self.obstacle_proj = nn.Linear(embed, hidden)
        self.candidate_proj = nn.Linear(embed, hidden, bias=False)
        self.head = nn.Sequential(nn.ReLU(), nn.Linear(hidden, 1))

    def scores(self, history: torch.Tensor, candidates: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(B, K) masked logits."""
        obstacle = self.obstacle_proj(self.history(history.flatten(1))).unsqueeze(1)
        s = self.head(obstacle + self.candidate_proj(self.candidate(candidates))).squeeze(-1)
        return s.masked_fill(~mask, MASKED_SCORE)

    def forward(self, history: torch.Tensor, candidates: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        s = self.scores(history, candidates, mask)
        return torch.softmax(s, dim=-1) * mask.to(s.dtype)


class CandidateDataset(BatchedDataset):
    def __init__(self, history: np.ndarray, candidates: np.ndarray, mask: np.ndarray, label: np.ndarray) -> None:
        self.history, self.candidates, self.mask = history, candidates, mask
        self.label = label.astype(np.int64)

    def __len__(self) -> int:
        return len(self.label)

    def __getitems__(self, indices: list[int]) -> dict[str, torch.Tensor]:
        idx = np.asarray(indices)
        return {"history": torch.from_numpy(self.history[idx]), "candidates": torch.from_numpy(self.candidates[idx]),
                "mask": torch.from_numpy(self.mask[idx]), "label": torch.from_numpy(self.label[idx])}


def candidate_nll(net: nn.Module, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, int]:
    """Cross-entropy of the labelled slot (its negative log-probability under the masked softmax)."""
    logp = torch.log_softmax(net.scores(batch["history"], batch["candidates"], batch["mask"]).float(), dim=-1)
    nll = -logp.gather(1, batch["label"][:, None]).squeeze(1)
    return nll.mean(), int(nll.shape[0])


class CandidateModel(TorchModel):
    """A PredictionModel over candidate slots: fit on labelled rows, predict_classes for every row."""

    output = OutputKind.CLASS_PROBABILITIES
    label_column: ClassVar[str]  # the `scene` column of TrainingData.labels holding the class index
    default_slots: ClassVar[int]  # K before a fit records the data's K (the export needs a fixed K)
    input_builder: ClassVar[str]  # the numpy function (in the subclass's module) building `candidates`

    @abstractmethod
    def candidate_inputs(self, features: dict[str, dict[str, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        """(candidates (N, K, F) float32, mask (N, K) bool) from the consumed candidate sub-key."""

    @abstractmethod
    def candidate_channels(self) -> list[str]:
        """Names of the F per-slot features, in order."""

    def candidate_dim(self) -> int:
        return len(self.candidate_channels())

    @property
    def slots(self) -> int:
        return int(self.params.get("candidate_slots", self.default_slots))

    def build_net(self) -> CandidateNet:
        # Initialised from the config's seed without touching the global RNG: a fresh model (and every
        # fit) starts from the same weights, so a seeded CPU run is reproducible.
        c = self.config
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(c.seed)
            return CandidateNet(c.history_steps, self.candidate_dim(), c.hidden, c.embed)

    def inputs(self, features: dict[str, dict[str, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        candidates, mask = self.candidate_inputs(features)
        return history_window(features["history"], self.config.history_steps), candidates, mask

    def applies_to(self, data: TrainingData) -> np.ndarray:
        """Rows with at least one candidate; the others have nothing to choose from."""
        return self.candidate_inputs(data.features)[1].any(axis=1)

    def fit(self, data: TrainingData) -> dict[str, Any]:
        if data.labels is None or self.label_column not in data.labels:
            raise ConfigError(f"model {self.name} needs the scene label column {self.label_column!r}",
                              model=self.name)
        history, candidates, mask = self.inputs(data.features)
        label = np.asarray(data.labels[self.label_column]).astype(np.int64)
        rows = np.flatnonzero(usable_rows(label, mask))
        if len(rows) == 0:
            raise ConfigError(f"no training row has a label in {self.label_column!r} and a candidate",
                              model=self.name)
        self.params["candidate_slots"] = int(mask.shape[1])
        self.net = self.build_net()
        ds = CandidateDataset(history[rows], candidates[rows], mask[rows], label[rows])
        initial = self.new_weights()
        result = fit(self.net, ds, data.groups()[rows], candidate_nll, training_fields(self.config), self.progress,
                     initial_state=initial, checkpoint=self.checkpoint)
        self.params["fit"] = result.report()
        self.params["warm_started"] = initial is not None
        self.params["signature"] = self.signature()
        return self.params["fit"]

    @torch.no_grad()
    def predict_classes(self, data: TrainingData) -> ClassPrediction:
        history, candidates, mask = self.inputs(data.features)
        self.net.eval()
        probs = np.zeros(mask.shape, np.float64)
        for a in range(0, len(mask), PREDICT_BATCH):
            b = slice(a, a + PREDICT_BATCH)
            probs[b] = self.net(torch.from_numpy(history[b]), torch.from_numpy(candidates[b]),
                                torch.from_numpy(mask[b])).numpy()
        # Renormalised in float64 so that every row with a candidate sums to 1 to double precision.
        total = probs.sum(axis=1, keepdims=True)
        probs = np.divide(probs, total, out=np.zeros_like(probs), where=total > 0)
        return ClassPrediction(probs, mask)

    def predict(self, features: dict[str, dict[str, np.ndarray]], steps: int) -> TrajectoryPrediction:
        raise ConfigError(f"model {self.name} is a classification model (class probabilities): use predict_classes",
                          model=self.name)

    def example(self, batch: int = 2) -> tuple[torch.Tensor, ...]:
        g = torch.Generator().manual_seed(0)
        history = torch.rand(batch, self.config.history_steps, len(HISTORY_CHANNELS), generator=g)
        candidates = torch.rand(batch, self.slots, self.candidate_dim(), generator=g)
        mask = torch.rand(batch, self.slots, generator=g) > 0.5
        mask[:, 0] = True
        return history, candidates, mask

    def signature(self) -> dict[str, Any]:
        h, k = self.config.history_steps, self.slots
        return {"inputs": [
            {"name": "history", "dtype": "float32", "shape": ["batch", h, len(HISTORY_CHANNELS)],
             "channels": list(HISTORY_CHANNELS), "built_by": "core.models.intentions.inputs.history_window"},
            {"name": "candidates", "dtype": "float32", "shape": ["batch", k, self.candidate_dim()],
             "channels": self.candidate_channels(), "built_by": f"core.models.intentions.inputs.{self.input_builder}"},
            {"name": "mask", "dtype": "bool", "shape": ["batch", k]}],
            "outputs": [{"name": "probabilities", "dtype": "float32", "shape": ["batch", k],
                         "meaning": "masked softmax over the candidate slots; all zero for a row without one"}],
            "opset": onnx_export.OPSET}

    def export_onnx(self) -> bytes:
        return onnx_export.export_module(self.net, self.example(), ["history", "candidates", "mask"],
                                         ["probabilities"])

def usable_rows(label: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(N,) bool: a class label (>= 0) naming an available slot. The annotation keeps labels inside the
    mask; a row that is not (a label past K, or on a masked slot) would have an infinite loss, so it is
    left out of training rather than trusted."""
    k = mask.shape[1]
    inside = (label >= 0) & (label < k)
    hit = np.zeros(len(label), bool)
    hit[inside] = mask[np.flatnonzero(inside), label[inside]]
    return hit


