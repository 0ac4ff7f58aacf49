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


def rank_one_logabsdet(w: Tensor, r: Tensor) -> Tensor:
    """log|det(I + w r^T)| = log|1 + r^T w| (matrix determinant lemma) -> [B]."""
    return torch.log(torch.abs(1.0 + (r * w).sum(-1)))
