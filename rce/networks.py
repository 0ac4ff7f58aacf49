"""Encoder/decoder builders shared by every model, sized from the domain's config.

Encoder: diagonal Gaussian q(z|x) = N(mu(x), diag exp(logvar(x))). Decoder: Bernoulli logits.
The architectures are the paper's appendix ("Implementation"); `width_scale` shrinks hidden
layers for smoke runs.
"""
from __future__ import annotations

from typing import Callable, Sequence

import torch
from torch import Tensor, nn


def scaled(width: int, width_scale: float) -> int:
    return max(4, int(round(width * width_scale)))


def mlp(sizes: Sequence[int], activation: Callable[[], nn.Module] = nn.ReLU) -> nn.Sequential:
    """Fully-connected layers sizes[0] -> ... -> sizes[-1], activation between (none at the end)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


class GaussianEncoder(nn.Module):
    """x [B, C, H, W] -> (mean [B, n_z], logvar [B, n_z])."""

    def __init__(self, body: nn.Module, n_z: int):
        super().__init__()
        self.body = body
        self.n_z = n_z

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        out = self.body(x)
        return out[:, : self.n_z], out[:, self.n_z :]


class BernoulliDecoder(nn.Module):
    """z [B, n_z] -> logits [B, C, H, W]."""

    def __init__(self, body: nn.Module, obs_shape: Sequence[int]):
        super().__init__()
        self.body = body
        self.obs_shape = tuple(obs_shape)

    def forward(self, z: Tensor) -> Tensor:
        return self.body(z).view(-1, *self.obs_shape)


def build_encoder(net_cfg, obs_shape: Sequence[int], n_z: int, width_scale: float = 1.0) -> GaussianEncoder:
    """The appendix's encoder for this domain: MLP 'in'-h1-h2-(2 n_z), or a conv stack."""
    if net_cfg.kind == "mlp":
        d_in = int(torch.tensor(obs_shape).prod())
        hidden = [scaled(h, width_scale) for h in net_cfg.encoder_hidden]
        return GaussianEncoder(nn.Sequential(nn.Flatten(), mlp([d_in, *hidden, 2 * n_z])), n_z)
    raise ValueError(f"unknown network kind {net_cfg.kind!r}; valid: mlp")


def build_decoder(net_cfg, obs_shape: Sequence[int], n_z: int, width_scale: float = 1.0) -> BernoulliDecoder:
    """The appendix's decoder for this domain: MLP n_z-h1-h2-'out' (logits), or a conv stack."""
    if net_cfg.kind == "mlp":
        d_out = int(torch.tensor(obs_shape).prod())
        hidden = [scaled(h, width_scale) for h in net_cfg.decoder_hidden]
        return BernoulliDecoder(mlp([n_z, *hidden, d_out]), obs_shape)
    raise ValueError(f"unknown network kind {net_cfg.kind!r}; valid: mlp")


def split_linear_params(out: Tensor, n_z: int, n_u: int) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Split a transition net's output [B, 2 n_z + n_z n_u + n_z] into (w, r, B [B, n_z, n_u], c)."""
    w, r = out[:, :n_z], out[:, n_z : 2 * n_z]
    b = out[:, 2 * n_z : 2 * n_z + n_z * n_u].reshape(-1, n_z, n_u)
    c = out[:, 2 * n_z + n_z * n_u :]
    return w, r, b, c


def linear_params_size(n_z: int, n_u: int) -> int:
    """l7 = 2 n_z + n_z n_u + n_z (the appendix's 10, 12, 32, 48 for its four domains)."""
    return 2 * n_z + n_z * n_u + n_z
