"""Closed-form Gaussian quantities used by the RCE and E2C losses (all per sample, [B]).

Diagonal Gaussians are given by (mean [B, n], log-variance [B, n]). The E2C transition
distribution has a full covariance C = A diag(var) A^T with A = I + v r^T (rank-one update).
"""
from __future__ import annotations

import math

import torch
from torch import Tensor

LOG_2PI = math.log(2.0 * math.pi)
LOGVAR_LIMIT = 10.0  # encoders' log-variances lie in (-10, 10): variances in (4.5e-5, 2.2e4)


def bounded_logvar(raw: Tensor, limit: float = LOGVAR_LIMIT) -> Tensor:
    """An encoder's log-variance head: limit * tanh(raw / limit), part of the architecture.

    exp(logvar) and exp(-logvar) enter the KL, entropy and log-density terms; an unbounded
    linear head lets one bad step overflow them to Inf (and the loss to NaN). The soft bound is
    smooth and strictly increasing, so gradients never vanish abruptly as at a clamp, and it is
    nearly the identity where encoders live (|raw| <= 3: within 3%).
    """
    return limit * torch.tanh(raw / limit)


def reparameterize(mean: Tensor, logvar: Tensor, eps: Tensor | None = None) -> Tensor:
    """z = mean + sigma * eps with eps ~ N(0, I) (Kingma & Welling's reparameterization)."""
    if eps is None:
        eps = torch.randn_like(mean)
    return mean + torch.exp(0.5 * logvar) * eps


def entropy_diag(logvar: Tensor) -> Tensor:
    """H(N(mu, diag sigma^2)) = 1/2 log((2 pi e)^n |Sigma|)  (appendix A, term 3)."""
    n = logvar.shape[-1]
    return 0.5 * (n * (LOG_2PI + 1.0) + logvar.sum(-1))


def log_prob_diag(z: Tensor, mean: Tensor, logvar: Tensor) -> Tensor:
    """log N(z; mean, diag exp(logvar)) = -1/2 [n log 2pi + log|Sigma| + (z-mu)^T Sigma^-1 (z-mu)].

    (The paper's appendix writes (2 pi e)^n inside the log; the density has (2 pi)^n. The
    difference is a constant and does not change the gradients; we use the exact density.)
    """
    n = z.shape[-1]
    maha = ((z - mean) ** 2 * torch.exp(-logvar)).sum(-1)
    return -0.5 * (n * LOG_2PI + logvar.sum(-1) + maha)


def kl_diag(mean_q: Tensor, logvar_q: Tensor, mean_p: Tensor, logvar_p: Tensor) -> Tensor:
    """KL(N(mu_q, Sigma_q) || N(mu_p, Sigma_p)) for diagonal covariances (appendix A, term 2):

    1/2 [tr(Sigma_p^-1 Sigma_q) + (mu_p - mu_q)^T Sigma_p^-1 (mu_p - mu_q) + log|Sigma_p|/|Sigma_q| - n].
    """
    inv_var_p = torch.exp(-logvar_p)
    return 0.5 * (
        (torch.exp(logvar_q) * inv_var_p).sum(-1)
        + ((mean_p - mean_q) ** 2 * inv_var_p).sum(-1)
        + (logvar_p - logvar_q).sum(-1)
        - mean_q.shape[-1]
    )


def kl_diag_std_normal(mean: Tensor, logvar: Tensor) -> Tensor:
    """KL(N(mu, diag sigma^2) || N(0, I))."""
    return 0.5 * (torch.exp(logvar) + mean**2 - 1.0 - logvar).sum(-1)


def kl_rank_one_to_diag(
    mean_q: Tensor,   # [B, n]   A mu + B u + o
    A: Tensor,        # [B, n, n] = I + v r^T
    logvar_0: Tensor, # [B, n]   the encoder's log-variance at x_t (C = A diag(var_0) A^T)
    logdet_A: Tensor, # [B]      log|det A| = log|1 + r^T v| (matrix determinant lemma)
    mean_p: Tensor,   # [B, n]
    logvar_p: Tensor, # [B, n]
) -> Tensor:
    """KL(N(mean_q, C) || N(mean_p, diag var_p)) with C = A diag(var_0) A^T (E2C's transition KL).

    = 1/2 [tr(Sigma_p^-1 C) + (mu_p - mu_q)^T Sigma_p^-1 (mu_p - mu_q) - n + log|Sigma_p| - log|C|],
    tr(Sigma_p^-1 C) = sum_ij A_ij^2 var_0_j / var_p_i, and log|C| = 2 log|det A| + sum log var_0.
    The log-determinant counts the variance once (a known defect of public E2C code counts it
    twice by mixing log-variance and log-std).
    """
    inv_var_p = torch.exp(-logvar_p)                                   # [B, n]
    trace = ((A**2) * torch.exp(logvar_0)[:, None, :]).sum(-1)         # [B, n] = diag(C)
    trace = (trace * inv_var_p).sum(-1)
    maha = ((mean_p - mean_q) ** 2 * inv_var_p).sum(-1)
    logdet_c = 2.0 * logdet_A + logvar_0.sum(-1)
    return 0.5 * (trace + maha - mean_q.shape[-1] + logvar_p.sum(-1) - logdet_c)


def kl_rank_one_to_diag_public(
    mean_q: Tensor, A: Tensor, logvar_0: Tensor, logdet_A: Tensor, mean_p: Tensor,
    logvar_p: Tensor,
) -> Tensor:
    """E2C's transition KL as public E2C ports print it (a variant, not the KL): the same as
    kl_rank_one_to_diag but with the log-determinant term 2 [sum(logvar_p - logvar_0) - log|det A|]
    (tung-nd/E2C-pytorch normal.py, `2 * (sum(q_z_next.logvar - q_z_next_pred.logvar) -
    torch.log(1 + sum(v*r)))`), which counts the variance ratio log|Sigma_p| / |Sigma_0| twice.
    = kl_rank_one_to_diag + 1/2 sum(logvar_p - logvar_0)."""
    exact = kl_rank_one_to_diag(mean_q, A, logvar_0, logdet_A, mean_p, logvar_p)
    return exact + 0.5 * (logvar_p - logvar_0).sum(-1)


def bce_with_logits_sum(logits: Tensor, target: Tensor) -> Tensor:
    """Bernoulli negative log-likelihood summed over every non-batch dim: [B]."""
    bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, target, reduction="none")
    return bce.flatten(1).sum(-1)
