"""Rank-one-update matrices I + w r^T: products, inverses (Sherman-Morrison), determinants."""
from __future__ import annotations

import torch
from torch import Tensor


def rank_one_matrix(w: Tensor, r: Tensor) -> Tensor:
    """I + w r^T for w, r [B, n] -> [B, n, n]."""
    eye = torch.eye(w.shape[-1], dtype=w.dtype, device=w.device)
    return eye + w[..., :, None] * r[..., None, :]


def rank_one_inverse(w: Tensor, r: Tensor) -> Tensor:
    """(I + w r^T)^-1 = I - w r^T / (1 + r^T w) (Sherman-Morrison) -> [B, n, n].

    RCE's w, r are non-negative, so 1 + r^T w >= 1 and the inverse always exists.
    """
    eye = torch.eye(w.shape[-1], dtype=w.dtype, device=w.device)
    denom = 1.0 + (r * w).sum(-1)                                     # [B]
    return eye - w[..., :, None] * r[..., None, :] / denom[..., None, None]


def rank_one_apply(w: Tensor, r: Tensor, x: Tensor) -> Tensor:
    """(I + w r^T) x without forming the matrix: x + w (r^T x), all [B, n]."""
    return x + w * (r * x).sum(-1, keepdim=True)


# |det| below which rank_one_logabsdet reads the floor: an exactly singular I + w r^T is a
# rounding artefact (a measure-zero set in exact arithmetic), which bf16 network outputs make
# reachable. Measured: a bf16 E2C pendulum run (quick, seed 0) hit 1 + r^T w == 0.0 exactly in
# one sample at epoch 51, batch 132, and its loss became inf (README, Precision).
LOGABSDET_FLOOR = 1e-6


def rank_one_logabsdet(w: Tensor, r: Tensor) -> Tensor:
    """log|det(I + w r^T)| = log|1 + r^T w| (matrix determinant lemma) -> [B], with |det|
    floored at LOGABSDET_FLOOR (there the value is log(floor) and the gradient 0): E2C's w and r
    are unconstrained, so its transition can pass through a singular A. Above the floor the
    value is exactly the unfloored one; RCE's w, r >= 0 give |det| >= 1."""
    return torch.log(torch.abs(1.0 + (r * w).sum(-1)).clamp_min(LOGABSDET_FLOOR))
