"""The interface every learned latent model offers the trainer, the evaluator and the planner."""
from __future__ import annotations

import torch
from torch import Tensor, nn

Batch = dict[str, Tensor]  # x [B, C, H, W], u [B, n_u], x_next [B, C, H, W] (float32)


class LatentModel(nn.Module):
    """A locally-linear controllable embedding: encoder, decoder and a local linear transition.

    The trainer only calls `begin_epoch` and `loss`; evaluation calls `encode`, `decode` and
    `predict`; the planner only sees `linearize` / `step` (z' = A z + B u + c).
    """

    n_z: int
    n_u: int

    def begin_epoch(self, epoch: int, n_epochs: int) -> None:
        """Hook for loss-weight schedules; most models have none."""

    def loss(self, batch: Batch) -> tuple[Tensor, dict[str, Tensor]]:
        """(scalar loss to minimise, named per-term means for logging)."""
        raise NotImplementedError

    def encode(self, x: Tensor) -> tuple[Tensor, Tensor]:
        return self.encoder(x)

    def encode_pair(self, x: Tensor, x_next: Tensor) -> tuple[tuple[Tensor, Tensor], tuple[Tensor, Tensor]]:
        """q(z|x_t) and q(z|x_{t+1}) in one encoder call on the stacked batch (one matmul of
        2B rows per layer instead of two of B): ((mu_t, mu_next), (logvar_t, logvar_next))."""
        mu, logvar = self.encoder(torch.cat([x, x_next]))
        return mu.chunk(2), logvar.chunk(2)

    def decode(self, z: Tensor) -> Tensor:
        return self.decoder(z)

    def linearize(self, z: Tensor, u: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The model's local linear transition at (z, u): (A [N,n,n], B [N,n,m], c [N,n])."""
        raise NotImplementedError

    def step(self, z: Tensor, u: Tensor) -> Tensor:
        """Forward prediction z' = A(z,u) z + B(z,u) u + c(z,u), linearized at (z, u) itself."""
        A, B, c = self.linearize(z, u)
        return (A @ z[..., None]).squeeze(-1) + (B @ u[..., None]).squeeze(-1) + c
