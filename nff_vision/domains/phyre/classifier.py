"""Rollout success classifier with divided space-time attention (TimeSformer-style), from timm's blocks.

Input: colour-coverage frames ``[B, T, 6, H, W]`` (``frames.py``), every ``frame_stride``-th frame of a
rollout. Each frame is cut into ``patch × patch`` patches (a strided convolution embeds them); every block
first attends across time for each patch (``[B·P, T, D]``), then across space within each frame with a CLS
token per frame (``[B·T, 1 + P, D]``) whose copies are averaged over frames after the block, as TimeSformer
does. The CLS token's final state gives the logit of "solved". timm's ``Block`` works on ``[B, N, C]``, so
divided attention is two reshapes. Trained from scratch (no weights can be downloaded here).
"""
from __future__ import annotations

import dataclasses

import torch
from timm.models.vision_transformer import Block
from torch import nn

from ...core.data import Trajectories
from ...core.registry import register_model
from ...runtime import model_device
from .frames import N_CHANNELS, FrameRenderer, frames_from_states
from .states import MaskBank


@dataclasses.dataclass
class ClassifierConfig:
    resolution: int = 64  # frames are resolution × resolution (phyre's 256 px / 4)
    patch: int = 16  # 4 x 4 patches a frame: 64 scene px each
    frames: int = 17  # rollout frames, 1 s apart (phyre's stride 60)
    frame_stride: int = 1  # the classifier sees every frame_stride-th frame
    dim: int = 64
    depth: int = 3
    heads: int = 4
    mlp_ratio: float = 2.0
    dropout: float = 0.1
    # weight of a ranking term in the loss, beside the BCE: the mean over every pair of a solving and a failing
    # rollout of the same task (ctx["task"]) in a batch of softplus(-(logit_solved - logit_failed)). Planning
    # only orders the candidates of one task, which the BCE over many tasks rewards no more than telling easy
    # tasks from hard ones. Train with train.group=task so a task's rollouts share a batch. 0 = BCE only.
    rank_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.resolution % self.patch:
            raise ValueError(f"resolution {self.resolution} is not a multiple of patch {self.patch}")
        if self.dim % self.heads:
            raise ValueError(f"dim {self.dim} is not a multiple of heads {self.heads}")
        if self.rank_weight < 0:
            raise ValueError(f"rank_weight {self.rank_weight} must be >= 0")

    @property
    def seen_frames(self) -> int:
        return len(range(0, self.frames, self.frame_stride))


class DividedBlock(nn.Module):
    """Temporal attention per patch, then spatial attention per frame (with that frame's CLS copy)."""

    def __init__(self, cfg: ClassifierConfig):
        super().__init__()
        kw = dict(num_heads=cfg.heads, mlp_ratio=cfg.mlp_ratio, qkv_bias=True, proj_drop=cfg.dropout)
        self.temporal = Block(cfg.dim, **kw)
        self.spatial = Block(cfg.dim, **kw)

    def forward(self, x: torch.Tensor, cls: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        B, T, P, D = x.shape
        x = self.temporal(x.transpose(1, 2).reshape(B * P, T, D)).view(B, P, T, D).transpose(1, 2)
        tokens = torch.cat([cls[:, None, None].expand(B, T, 1, D), x], 2).reshape(B * T, 1 + P, D)
        tokens = self.spatial(tokens).view(B, T, 1 + P, D)
        return tokens[:, :, 1:], tokens[:, :, 0].mean(1)


class RolloutClassifier(nn.Module):
    """Logit of "this rollout solves its task" from frames ``[B, T_seen, 6, H, W]``."""

    def __init__(self, cfg: ClassifierConfig):
        super().__init__()
        self.cfg = cfg
        n_patch = (cfg.resolution // cfg.patch) ** 2
        self.embed = nn.Conv2d(N_CHANNELS, cfg.dim, cfg.patch, cfg.patch)
        self.pos_space = nn.Parameter(torch.zeros(1, 1, n_patch, cfg.dim))
        self.pos_time = nn.Parameter(torch.zeros(1, cfg.seen_frames, 1, cfg.dim))
        self.cls = nn.Parameter(torch.zeros(1, cfg.dim))
        for p in (self.pos_space, self.pos_time, self.cls):
            nn.init.trunc_normal_(p, std=0.02)
        self.blocks = nn.ModuleList(DividedBlock(cfg) for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(cfg.dim)
        self.head = nn.Linear(cfg.dim, 1)
        self.bank: MaskBank | None = None  # data, not weights: the masks of the scenes being judged
        self.renderer: FrameRenderer | None = None

    def attach(self, bank: MaskBank) -> "RolloutClassifier":
        self.bank, self.renderer = bank, FrameRenderer(bank, self.cfg.resolution)
        return self

    def frames(self, q: torch.Tensor, ctx: dict[str, torch.Tensor], valid: torch.Tensor | None = None) -> torch.Tensor:
        """The frames the classifier sees ``[B, T_seen, 6, H, W]`` of state rollouts ``q`` ``[B, frames, N, 3]``
        (``states`` coordinates; ctx obj_id, color, theta0 ``[B, N]`` rows of the attached bank)."""
        self._check()
        q = self.select(q)
        extent = self.bank.extent[ctx["obj_id"].cpu()].to(q.device)
        return frames_from_states(self.renderer, q, ctx, extent, valid)

    @torch.no_grad()
    def predict(self, obj_id: torch.Tensor, color: torch.Tensor, com: torch.Tensor, rotation: torch.Tensor,
                batch: int = 256) -> torch.Tensor:
        """P(solved) ``[B]`` of rollouts given as motions: com ``[B, frames, N, 2]`` px, rotation
        ``[B, frames, N]`` rad since frame 0 (real or predicted), obj_id and color ``[B, N]``; rendered and
        judged on the classifier's device, returned on the CPU."""
        self._check()
        dev = model_device(self)
        out = []
        for lo in range(0, len(obj_id), batch):
            s = slice(lo, lo + batch)
            x = self.renderer.render(obj_id[s], color[s], self.select(com[s]).to(dev), self.select(rotation[s]).to(dev))
            out.append(torch.sigmoid(self(x)).cpu())
        return torch.cat(out) if out else torch.zeros(0)

    def _check(self) -> None:
        if self.renderer is None:
            raise RuntimeError("no mask bank attached: call classifier.attach(bank) first")

    def loss(self, batch: Trajectories) -> torch.Tensor:
        """Binary cross-entropy against ``ctx['status']`` (1 solved), plus ``rank_weight`` times
        ``rank_loss``; in training, each rollout is mirrored left-right with probability 1/2 (gravity is
        vertical, so a mirrored rollout has the same outcome)."""
        x = self.frames(batch.q, batch.ctx, batch.valid)
        if self.training:
            flip = torch.rand(len(x), device=x.device) < 0.5
            x = torch.where(flip[:, None, None, None, None], x.flip(-1), x)
        solved = batch.ctx["status"] > 0
        logit = self(x)
        loss = nn.functional.binary_cross_entropy_with_logits(logit, solved.float())
        if self.cfg.rank_weight:
            loss = loss + self.cfg.rank_weight * rank_loss(logit, solved, batch.ctx["task"])
        return loss

    def select(self, frames: torch.Tensor) -> torch.Tensor:
        """Every ``frame_stride``-th frame of full rollouts ``[B, frames, ...]`` (frames or states)."""
        if frames.shape[1] != self.cfg.frames:
            raise ValueError(f"rollouts must have {self.cfg.frames} frames; got {frames.shape[1]}")
        return frames[:, :: self.cfg.frame_stride]

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        B, T = frames.shape[:2]
        if T != self.cfg.seen_frames:
            raise ValueError(f"expected {self.cfg.seen_frames} frames (see select()); got {T}")
        x = self.embed(frames.flatten(0, 1)).flatten(2).transpose(1, 2)  # [B·T, P, D]
        x = x.view(B, T, -1, self.cfg.dim) + self.pos_space + self.pos_time
        cls = self.cls.expand(B, -1)
        for blk in self.blocks:
            x, cls = blk(x, cls)
        return self.head(self.norm(cls))[:, 0]


def rank_loss(logit: torch.Tensor, solved: torch.Tensor, task: torch.Tensor) -> torch.Tensor:
    """Mean of ``softplus(-(logit[i] - logit[j]))`` over the pairs (i solved, j not) of the same task:
    logits ``[B]``, solved (bool) and task ids ``[B]``; zero (with a gradient) when the batch has no pair."""
    pair = solved[:, None] & ~solved[None, :] & (task[:, None] == task[None, :])  # [B, B]
    margin = logit[:, None] - logit[None, :]
    return nn.functional.softplus(-margin[pair]).mean() if pair.any() else logit.sum() * 0


@register_model("phyre_classifier", ClassifierConfig, domain="phyre")
def build_classifier(cfg: ClassifierConfig) -> RolloutClassifier:
    return RolloutClassifier(cfg)
