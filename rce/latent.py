"""The interface every learned latent model offers the trainer, the evaluator and the planner."""
from __future__ import annotations

import torch
from torch import Tensor, nn

Batch = dict[str, Tensor]  # x [B, C, H, W], u [B, n_u], x_next [B, C, H, W] (float32)


def check_variant(variant: str, variants: dict[str, str], model: str) -> str:
    """A model's named variant (model.params.variant): one of `variants`, else a ValueError
    naming the valid ones."""
    if variant not in variants:
        raise ValueError(f"unknown {model} variant {variant!r}; valid: {', '.join(variants)}")
    return variant


class LatentModel(nn.Module):
    """A locally-linear controllable embedding: encoder, decoder and a local linear transition.

    The trainer only calls `begin_epoch` and `loss`; evaluation calls `encode`, `decode` and
    `predict`; the planner only sees `linearize` / `step` (z' = A z + B u + c).

    Mixed precision (SPEC section 3): while `autocast_dtype` is set (the trainer sets it for
    precision=bf16 and resets it after), every network runs through `forward_net()`: its matmuls and
    convolutions under torch.autocast in that dtype, its outputs cast back to float32, so the
    loss terms, their reductions, KL terms, log-determinants and Sherman-Morrison stay float32,
    as do the parameters and the optimizer state. Evaluation and planning run in float32.
    """

    n_z: int
    n_u: int
    autocast_dtype: torch.dtype | None = None

    def forward_net(self, module: nn.Module, *args: Tensor):
        """module(*args): under autocast while autocast_dtype is set, outputs as float32."""
        if self.autocast_dtype is None:
            return module(*args)
        with torch.autocast(device_type=args[0].device.type, dtype=self.autocast_dtype):
            out = module(*args)
        return tuple(o.float() for o in out) if isinstance(out, tuple) else out.float()

    def begin_epoch(self, epoch: int, n_epochs: int) -> None:
        """Hook for loss-weight schedules; most models have none."""

    def loss(self, batch: Batch) -> tuple[Tensor, dict[str, Tensor]]:
        """(scalar loss to minimise, named per-term means for logging)."""
        raise NotImplementedError

    def encode(self, x: Tensor) -> tuple[Tensor, Tensor]:
        return self.forward_net(self.encoder, x)

    def encode_pair(self, x: Tensor, x_next: Tensor) -> tuple[tuple[Tensor, Tensor], tuple[Tensor, Tensor]]:
        """q(z|x_t) and q(z|x_{t+1}) in one encoder call on the stacked batch (one matmul of
        2B rows per layer instead of two of B): ((mu_t, mu_next), (logvar_t, logvar_next))."""
        mu, logvar = self.forward_net(self.encoder, torch.cat([x, x_next]))
        return mu.chunk(2), logvar.chunk(2)

    def decode(self, z: Tensor) -> Tensor:
        return self.forward_net(self.decoder, z)

    def linearize(self, z: Tensor, u: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The model's local linear transition at (z, u): (A [N,n,n], B [N,n,m], c [N,n])."""
        raise NotImplementedError

    def step(self, z: Tensor, u: Tensor) -> Tensor:
        """Forward prediction z' = A(z,u) z + B(z,u) u + c(z,u), linearized at (z, u) itself."""
        A, B, c = self.linearize(z, u)
        return (A @ z[..., None]).squeeze(-1) + (B @ u[..., None]).squeeze(-1) + c
