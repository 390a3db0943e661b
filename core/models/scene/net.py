"""The scene network: a vectorized encoder (VectorNet-style polyline subgraphs, attention from the
target to its context) and a multi-modal decoder.

- The target's history and each neighbour's are flattened over time into one token each (an MLP).
- Each distinct lane piece of the batch (or the frame, on board) is encoded once, in its own frame, by a
  two-layer point MLP with max-pooling (VectorNet's subgraph). Each target's lane token is then an MLP
  of that piece token beside the piece's pose in the target's frame and its lane relation (HiVT's and
  QCNet's split of what is shared from what is relative): the costly point MLP runs once per piece, not
  once per piece and target.
- `layers` pre-norm attention blocks let the target token read the lane and agent tokens (and itself,
  so that a target alone on an empty road still attends to something).
- K learned mode queries, added to the target token, are decoded into K trajectories of `steps` points
  and a score each. Every trajectory is an offset from constant velocity along the current heading,
  and the offset layer starts near zero: an untrained network predicts the baseline.

Inputs are scaled as core.models.inputs (metres / 10); outputs are metres in the obstacle frame:
modes (B, K, T, 2) and logits (B, K). SceneExport returns probabilities (softmax) for ONNX.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from core.models.inputs import HISTORY_CHANNELS, POSITION_SCALE_M, SPEED_SCALE_MPS
from core.models.scene.inputs import AGENT_CHANNELS, PIECE_CHANNELS, POSE_CHANNELS

_MASKED = -1e4  # added to the scores of absent tokens (finite, so a fully masked row stays finite)


def _mlp(inputs: int, hidden: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inputs, hidden), nn.LayerNorm(hidden), nn.ReLU(), nn.Linear(hidden, out))


class PolylineEncoder(nn.Module):
    def __init__(self, channels: int, hidden: int) -> None:
        super().__init__()
        self.point1 = nn.Sequential(nn.Linear(channels, hidden), nn.LayerNorm(hidden), nn.ReLU())
        # VectorNet's second layer reads each point beside its polyline's pooled feature: one linear map
        # of the concatenation, computed as two so the pooled half is done once per polyline.
        self.point2, self.pooled2 = nn.Linear(hidden, hidden), nn.Linear(hidden, hidden, bias=False)
        self.norm2 = nn.LayerNorm(hidden)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """(S, P, C) points, every one present → (S, D) tokens."""
        p = self.point1(points)
        g = p.max(dim=-2).values
        p = F.relu(self.norm2(self.point2(p) + self.pooled2(g).unsqueeze(-2)))
        return p.max(dim=-2).values


class TargetAttention(nn.Module):
    """One pre-norm block: the target token attends to the context tokens, then a feed-forward layer."""

    def __init__(self, hidden: int, heads: int) -> None:
        super().__init__()
        self.heads, self.head_dim = heads, hidden // heads
        self.norm_q, self.norm_kv, self.norm_ff = nn.LayerNorm(hidden), nn.LayerNorm(hidden), nn.LayerNorm(hidden)
        self.q, self.kv, self.out = nn.Linear(hidden, hidden), nn.Linear(hidden, 2 * hidden), nn.Linear(hidden, hidden)
        self.ff = nn.Sequential(nn.Linear(hidden, 2 * hidden), nn.ReLU(), nn.Linear(2 * hidden, hidden))

    def forward(self, x: torch.Tensor, context: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        b, s, d = context.shape
        q = self.q(self.norm_q(x)).view(b, self.heads, 1, self.head_dim)
        k, v = self.kv(self.norm_kv(context)).view(b, s, 2, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)
        scores = q @ k.transpose(-1, -2) / math.sqrt(self.head_dim) + ((mask - 1.0) * -_MASKED).view(b, 1, 1, s)
        attended = (torch.softmax(scores, dim=-1) @ v).reshape(b, d)
        x = x + self.out(attended)
        return x + self.ff(self.norm_ff(x))


class SceneNet(nn.Module):
    def __init__(self, steps: int = 30, modes: int = 6, hidden: int = 64, heads: int = 4, layers: int = 2,
                 history_steps: int = 20, step_s: float = 0.1) -> None:
        super().__init__()
        self.steps, self.modes = steps, modes
        self.target = _mlp(history_steps * len(HISTORY_CHANNELS), hidden, hidden)
        self.agent = _mlp(history_steps * len(AGENT_CHANNELS), hidden, hidden)
        self.piece = PolylineEncoder(len(PIECE_CHANNELS), hidden)
        self.lane = _mlp(hidden + len(POSE_CHANNELS), hidden, hidden)
        self.blocks = nn.ModuleList(TargetAttention(hidden, heads) for _ in range(layers))
        self.mode_queries = nn.Parameter(torch.randn(modes, hidden) * 0.5)
        self.decoder = nn.Sequential(nn.LayerNorm(hidden), nn.Linear(hidden, 2 * hidden), nn.ReLU())
        self.offsets = nn.Linear(2 * hidden, steps * 2)
        self.score = nn.Linear(2 * hidden, 1)
        # Near zero, not zero: the modes start at constant velocity but apart, so winner-takes-all can
        # pull each its own way.
        nn.init.normal_(self.offsets.weight, std=1e-3)
        nn.init.zeros_(self.offsets.bias)
        # Displacement (scaled) per step of an obstacle at the speed channel's value, along its heading.
        prior = torch.arange(1, steps + 1, dtype=torch.float32) * (SPEED_SCALE_MPS * step_s / POSITION_SCALE_M)
        self.register_buffer("prior_steps", prior, persistent=False)

    def forward(self, history: torch.Tensor, agents: torch.Tensor, agent_mask: torch.Tensor, pieces: torch.Tensor,
                lane_index: torch.Tensor, lane_pose: torch.Tensor, lane_mask: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        b = history.shape[0]
        x = self.target(history.reshape(b, -1))
        agent_tokens = self.agent(agents.reshape(b, agents.shape[1], -1)) * agent_mask.unsqueeze(-1)
        shared = self.piece(pieces)[lane_index]  # (B, M, D): each piece encoded once, read by every slot
        lane_tokens = self.lane(torch.cat([shared, lane_pose], dim=-1)) * lane_mask.unsqueeze(-1)
        context = torch.cat([x.unsqueeze(1), lane_tokens, agent_tokens], dim=1)
        mask = torch.cat([torch.ones_like(lane_mask[:, :1]), lane_mask, agent_mask], dim=1)
        for block in self.blocks:
            x = block(x, context, mask)
        h = self.decoder(x.unsqueeze(1) + self.mode_queries.unsqueeze(0))  # (B, K, 2D)
        speed = history[:, -1, 4]
        cv = torch.stack([speed.unsqueeze(1) * self.prior_steps, torch.zeros_like(speed).unsqueeze(1)
                          .expand(b, self.steps)], dim=-1)  # (B, T, 2)
        modes = cv.unsqueeze(1) + self.offsets(h).view(b, self.modes, self.steps, 2)
        return modes * POSITION_SCALE_M, self.score(h).squeeze(-1)


class SceneExport(nn.Module):
    """What a bundle runs: the network with probabilities instead of logits."""

    def __init__(self, net: SceneNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, history: torch.Tensor, agents: torch.Tensor, agent_mask: torch.Tensor, pieces: torch.Tensor,
                lane_index: torch.Tensor, lane_pose: torch.Tensor, lane_mask: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        modes, logits = self.net(history, agents, agent_mask, pieces, lane_index, lane_pose, lane_mask)
        return modes, F.softmax(logits, dim=-1)


def multimodal_loss(modes: torch.Tensor, logits: torch.Tensor, target: torch.Tensor, valid: torch.Tensor,
                    mode_weight: float, top_weight: float = 0.0, central_weight: float = 0.0,
                    score_temperature_m: float = 0.0) -> torch.Tensor:
    """Winner-takes-all: the mode nearest the ground truth at its last valid step (Argoverse picks by
    endpoint) is regressed with a smooth L1 over the valid steps, and its index is the cross-entropy
    target of the scores. With `score_temperature_m` > 0 the scores' target is soft instead: each mode
    in proportion to exp(−its mean distance to the truth / temperature), so a mode that is always close
    earns probability even where another is closest. Metres in, metres out."""
    v = valid.to(modes.dtype)
    last = (v * torch.arange(1, v.shape[1] + 1, device=v.device)).argmax(dim=1)  # last valid step
    index = last.view(-1, 1, 1, 1).expand(-1, modes.shape[1], 1, 2)
    end_pred = modes.gather(2, index).squeeze(2)  # (B, K, 2)
    end_true = target.gather(1, last.view(-1, 1, 1).expand(-1, 1, 2))  # (B, 1, 2)
    best = (end_pred - end_true).norm(dim=-1).argmin(dim=1)
    rows = torch.arange(len(best), device=best.device)
    if score_temperature_m > 0:
        distance = ((modes - target.unsqueeze(1)).norm(dim=-1) * v.unsqueeze(1)).sum(-1) / v.sum(-1, keepdim=True)
        soft = torch.softmax(-distance.detach() / score_temperature_m, dim=-1)
        score_loss = -(soft * F.log_softmax(logits, dim=-1)).sum(-1).mean()
    else:
        score_loss = F.cross_entropy(logits, best)
    loss = _regression(modes[rows, best], target, v) + mode_weight * score_loss
    if central_weight > 0:
        # Mode 0 regressed on every sample: the central guess, which the others leave to specialise.
        loss = loss + central_weight * _regression(modes[:, 0], target, v)
    if top_weight > 0:
        # The most probable mode is what a single-trajectory consumer reads (and ADE / FDE score):
        # regressing it too keeps it a good guess on its own, where WTA alone lets it specialise.
        loss = loss + top_weight * _regression(modes[rows, logits.argmax(dim=1)], target, v)
    return loss


def _regression(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    reg = F.smooth_l1_loss(pred, target, reduction="none").sum(-1)
    return (reg * valid).sum() / valid.sum().clamp(min=1.0)
