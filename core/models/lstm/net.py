"""The trajectory networks of the paper: an LSTM over the obstacle's history and an autoregressive
decoder that, at every step, concatenates its hidden state with the (optional) MobileNetV2 feature of
the semantic-map raster, maps that through an MLP to the next relative position, and feeds it back.

Outputs are in the obstacle frame, metres: (B, T, 2) positions, or with uncertainty (B, T, 5):
μx, μy, σx, σy, ρ with σ = softplus(.) + σ_min and ρ = 0.99·tanh(.), already transformed, so the
exported ONNX graph returns final values. The decoder is a fixed unroll of `steps`, which is what ONNX
exports.
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from core.errors import ConfigError
from core.models.inputs import HISTORY_CHANNELS, POSITION_SCALE_M, SPEED_SCALE_MPS

SIGMA_MIN_M = 0.01
RHO_MAX = 0.99


class RasterEncoder(nn.Module):
    """torchvision's MobileNetV2 feature extractor, global-pooled and projected to `out_dim`.

    No pretrained weights are downloaded: it trains from scratch, or starts from a local state-dict file
    of torchvision's mobilenet_v2 (e.g. ImageNet weights copied onto the worker) when one is given."""

    def __init__(self, out_dim: int, width_mult: float = 1.0, init_weights: str | None = None) -> None:
        super().__init__()
        from torchvision.models import mobilenet_v2

        net = mobilenet_v2(weights=None, width_mult=width_mult)
        if init_weights:
            path = Path(init_weights)
            if not path.is_file():
                raise ConfigError("MobileNetV2 init weights file not found", path=str(path))
            state = torch.load(path, map_location="cpu", weights_only=True)
            missing, unexpected = net.load_state_dict(state, strict=False)
            if [k for k in missing if k.startswith("features.")]:
                raise ConfigError("init weights do not match MobileNetV2 at this width_mult", path=str(path),
                                  missing=len(missing), unexpected=len(unexpected))
        self.features = net.features
        self.project = nn.Linear(net.last_channel, out_dim)
        # ImageNet statistics in BGR order; harmless when training from scratch, needed for init weights.
        self.register_buffer("mean", torch.tensor([0.406, 0.456, 0.485]).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor([0.225, 0.224, 0.229]).view(1, 3, 1, 1), persistent=False)

    def forward(self, raster: torch.Tensor) -> torch.Tensor:
        x = self.features((raster - self.mean) / self.std)
        return F.relu(self.project(torch.flatten(F.adaptive_avg_pool2d(x, 1), 1)))


class TrajectoryNet(nn.Module):
    def __init__(self, steps: int = 30, hidden: int = 128, embed: int = 64, map_dim: int = 0,
                 uncertainty: bool = False, width_mult: float = 1.0, init_weights: str | None = None,
                 step_s: float = 0.1, velocity_prior: bool = True) -> None:
        super().__init__()
        self.steps, self.uncertainty, self.velocity_prior = steps, uncertainty, velocity_prior
        # Scaled displacement per step of an obstacle at the speed channel's value, along its heading.
        self.prior_gain = SPEED_SCALE_MPS * step_s / POSITION_SCALE_M
        self.encoder = RasterEncoder(map_dim, width_mult, init_weights) if map_dim > 0 else None
        self.history_embed = nn.Sequential(nn.Linear(len(HISTORY_CHANNELS), embed), nn.ReLU())
        self.history_lstm = nn.LSTM(embed, hidden, batch_first=True)
        self.step_embed = nn.Sequential(nn.Linear(4, embed), nn.ReLU())
        self.decoder = nn.LSTMCell(embed, hidden)
        out = 5 if uncertainty else 2
        self.head = nn.Sequential(nn.Linear(hidden + map_dim, hidden), nn.ReLU(), nn.Linear(hidden, out))
        if velocity_prior:
            # The head learns a correction to constant velocity: zero at initialisation, so an untrained
            # network already predicts the baseline and training spends its capacity on what CV misses.
            nn.init.zeros_(self.head[-1].weight)
            nn.init.zeros_(self.head[-1].bias)

    def forward(self, history: torch.Tensor, raster: torch.Tensor | None = None) -> torch.Tensor:
        b = history.shape[0]
        _, (h, c) = self.history_lstm(self.history_embed(history))
        h, c = h[0], c[0]
        context = self.encoder(raster) if self.encoder is not None else None
        pos = history.new_zeros(b, 2)  # current position, scaled obstacle frame
        prior = torch.zeros_like(pos)
        if self.velocity_prior:
            prior = torch.stack([history[:, -1, 4] * self.prior_gain, torch.zeros_like(history[:, -1, 4])], dim=1)
        outputs = []
        for _ in range(self.steps):
            feat = h if context is None else torch.cat([h, context], dim=1)
            raw = self.head(feat)
            step = prior + raw[:, :2]
            pos = pos + step
            if self.uncertainty:
                sigma = F.softplus(raw[:, 2:4]) + SIGMA_MIN_M / POSITION_SCALE_M
                rho = RHO_MAX * torch.tanh(raw[:, 4:5])
                outputs.append(torch.cat([pos, sigma, rho], dim=1))
            else:
                outputs.append(pos)
            h, c = self.decoder(self.step_embed(torch.cat([pos, step], dim=1)), (h, c))
        out = torch.stack(outputs, dim=1)
        # Back to metres: positions and σ scale, ρ does not.
        if self.uncertainty:
            return torch.cat([out[..., :4] * POSITION_SCALE_M, out[..., 4:]], dim=-1)
        return out * POSITION_SCALE_M


def masked_mse(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean squared error in (m / POSITION_SCALE)² over the valid future steps."""
    err = ((pred[..., :2] - target) / POSITION_SCALE_M).pow(2).sum(-1)
    w = valid.to(err.dtype)
    return (err * w).sum() / w.sum().clamp(min=1.0)


def masked_distance(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean Euclidean error in m / POSITION_SCALE over the valid future steps (ε keeps the gradient finite
    at zero error): what ADE measures, so the near steps are not traded for the far ones as squared
    errors dominated by the 3 s points would."""
    err = ((pred[..., :2] - target) / POSITION_SCALE_M).pow(2).sum(-1).add(1e-12).sqrt()
    w = valid.to(err.dtype)
    return (err * w).sum() / w.sum().clamp(min=1.0)


def gaussian_nll(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Bivariate Gaussian negative log-likelihood per valid step (in scaled units, so it is O(1))."""
    p = pred.float() / torch.tensor([POSITION_SCALE_M] * 4 + [1.0], device=pred.device)
    t = target.float() / POSITION_SCALE_M
    mx, my, sx, sy, rho = p.unbind(-1)
    dx, dy = (t[..., 0] - mx) / sx, (t[..., 1] - my) / sy
    one_m_r2 = (1 - rho * rho).clamp(min=1e-6)
    z = (dx * dx + dy * dy - 2 * rho * dx * dy) / one_m_r2
    nll = 0.5 * z + torch.log(sx) + torch.log(sy) + 0.5 * torch.log(one_m_r2) + torch.log(torch.tensor(2 * torch.pi))
    w = valid.to(nll.dtype)
    return (nll * w).sum() / w.sum().clamp(min=1.0)
